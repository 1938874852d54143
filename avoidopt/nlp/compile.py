"""Compile an active Pyomo model into an NLP with exact sparse derivatives (CasADi SX).

One memoised walk over the objective and the active constraints turns every Pyomo
expression node into a CasADi SX node (shared sub-expressions are translated once, so the
expression DAG stays a DAG); variables become the NLP's unknowns, mutable parameters and
fixed variables become NLP parameters. CasADi then produces the gradient, the sparse
constraint Jacobian and the lower triangle of the Lagrangian Hessian.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pyomo.core.expr as EXPR  # noqa: N812 (Pyomo's own convention)
import pyomo.environ as pyo
from pyomo.core.base.expression import ExpressionData
from pyomo.core.base.param import ParamData
from pyomo.core.base.var import VarData
from pyomo.core.expr.numvalue import native_numeric_types

from avoidopt.errors import CompileError

_UNARY = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
    "log10": ca.log10, "sqrt": ca.sqrt, "asin": ca.asin, "acos": ca.acos, "atan": ca.atan,
    "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "asinh": ca.asinh, "acosh": ca.acosh,
    "atanh": ca.atanh, "ceil": ca.ceil, "floor": ca.floor,
}


def _sum(_, data):
    out = data[0]
    for d in data[1:]:
        out = out + d
    return out


def _product(_, data):
    return data[0] * data[1]


def _division(_, data):
    return data[0] / data[1]


def _power(_, data):
    base, exponent = data
    if isinstance(exponent, float) and exponent == 2.0:
        return base * base
    return base ** exponent


def _negation(_, data):
    return -data[0]


def _unary(node, data):
    name = node.getname()
    if name not in _UNARY:
        raise CompileError(f"unsupported function {name!r} in expression")
    return _UNARY[name](data[0])


def _abs(_, data):
    return ca.fabs(data[0])


def _if(_, data):
    return ca.if_else(data[0], data[1], data[2])


def _passthrough(_, data):
    return data[0]


def _max(_, data):
    out = data[0]
    for d in data[1:]:
        out = ca.fmax(out, d)
    return out


def _min(_, data):
    out = data[0]
    for d in data[1:]:
        out = ca.fmin(out, d)
    return out


_HANDLERS = [
    (EXPR.SumExpressionBase, _sum),
    (EXPR.MonomialTermExpression, _product),
    (EXPR.ProductExpression, _product),
    (EXPR.DivisionExpression, _division),
    (EXPR.PowExpression, _power),
    (EXPR.NegationExpression, _negation),
    (EXPR.AbsExpression, _abs),
    (EXPR.UnaryFunctionExpression, _unary),
    (EXPR.Expr_ifExpression, _if),
    (EXPR.MaxExpression, _max),
    (EXPR.MinExpression, _min),
    (ExpressionData, _passthrough),
]


class _ToCasadi(EXPR.StreamBasedExpressionVisitor):
    """Pyomo expression -> CasADi SX, memoised on node identity across walks."""

    def __init__(self, compiler: PyomoCompiler):
        super().__init__()
        self.c = compiler
        self.dispatch: dict[type, Any] = {}

    def beforeChild(self, node, child, child_idx):
        if type(child) in native_numeric_types:
            return False, float(child)
        hit = self.c.memo.get(id(child))
        if hit is not None:
            return False, hit
        if not child.is_expression_type():
            return False, self.c.leaf(child)
        return True, None

    def exitNode(self, node, data):
        handler = self.dispatch.get(type(node))
        if handler is None:
            for base, h in _HANDLERS:
                if isinstance(node, base):
                    handler = h
                    break
            else:
                raise CompileError(f"unsupported Pyomo expression type {type(node).__name__}")
            self.dispatch[type(node)] = handler
        out = handler(node, data)
        self.c.memo[id(node)] = out
        self.c.keep.append(node)
        return out


def _intern(node, index: dict[int, int], items: list, syms: list, prefix: str) -> ca.SX:
    """The SX symbol of ``node``, created on first sight (NLP order = order of discovery)."""
    k = index.get(id(node))
    if k is None:
        k = index[id(node)] = len(items)
        items.append(node)
        syms.append(ca.SX.sym(f"{prefix}{k}"))
    return syms[k]


class PyomoCompiler:
    """Holds the symbol tables of one compilation."""

    def __init__(self) -> None:
        self.memo: dict[int, Any] = {}
        self.keep: list[Any] = []  # keeps visited nodes alive so ids stay unique
        self.var_index: dict[int, int] = {}
        self.vars: list[VarData] = []
        self.x_syms: list[ca.SX] = []
        self.param_index: dict[int, int] = {}
        self.params: list[Any] = []
        self.p_syms: list[ca.SX] = []
        self.visitor = _ToCasadi(self)

    def leaf(self, node) -> Any:
        """SX for a leaf: a variable, a parameter, or a number."""
        if isinstance(node, VarData):
            if node.fixed:
                return self._param(node)
            return _intern(node, self.var_index, self.vars, self.x_syms, "x")
        if isinstance(node, ParamData) and node.parent_component().mutable:
            return self._param(node)
        if node.is_constant() or isinstance(node, ParamData):
            return float(pyo.value(node))
        raise CompileError(f"unsupported leaf {node!r} of type {type(node).__name__}")

    def _param(self, node) -> ca.SX:
        return _intern(node, self.param_index, self.params, self.p_syms, "p")

    def to_sx(self, expr) -> Any:
        """Translate one Pyomo expression (or number)."""
        if expr is None:
            return None
        if type(expr) in native_numeric_types:
            return float(expr)
        hit = self.memo.get(id(expr))
        if hit is not None:
            return hit
        if not expr.is_expression_type():
            return self.leaf(expr)
        return self.visitor.walk_expression(expr)


@dataclass
class CompiledNLP:
    """An NLP ``min f(x; p) s.t. lbg(p) <= g(x; p) <= ubg(p), lbx <= x <= ubx``.

    Attributes:
        variables: Pyomo variables, in NLP order.
        constraints: Pyomo constraints, in NLP order.
        params: Pyomo mutable parameters (and fixed variables), in NLP order.
        objective: The active Pyomo objective.
        sense: +1 to minimise, -1 when the Pyomo objective maximises.
        jac_rows, jac_cols: Constraint-Jacobian sparsity (nonzero order).
        hess_rows, hess_cols: Lower-triangular Lagrangian-Hessian sparsity.
        compile_s: Seconds spent walking Pyomo and building derivatives (or loading them).
        cached: Whether the functions came from the on-disk cache.
        backend: ``sx`` (CasADi's SX virtual machine) or ``c`` (generated C library).
    """

    variables: list[VarData]
    constraints: list[Any]
    params: list[Any]
    objective: Any
    sense: float
    fn_f: ca.Function
    fn_grad: ca.Function
    fn_g: ca.Function
    fn_jac: ca.Function
    fn_hess: ca.Function
    fn_bounds: ca.Function
    jac_rows: np.ndarray
    jac_cols: np.ndarray
    hess_rows: np.ndarray
    hess_cols: np.ndarray
    compile_s: float
    symbols: dict[str, Any] = field(default_factory=dict, repr=False)
    cached: bool = False
    x_scaling: np.ndarray | None = None
    g_scaling: np.ndarray | None = None
    obj_scaling: float = 1.0
    backend: str = "sx"
    sx_functions: dict[str, ca.Function] = field(default_factory=dict, repr=False)
    cache_entry: Any = None

    def read_scaling(self, model: pyo.ConcreteModel) -> None:
        """Take user scaling from the model's ``scaling_factor`` suffix, if it has one."""
        suffix = getattr(model, "scaling_factor", None)
        if suffix is None or not len(suffix):
            self.x_scaling = self.g_scaling = None
            self.obj_scaling = 1.0
            return
        self.x_scaling = np.array([float(suffix.get(v, 1.0)) for v in self.variables])
        self.g_scaling = np.array([float(suffix.get(c, 1.0)) for c in self.constraints])
        self.obj_scaling = float(suffix.get(self.objective, 1.0))

    def expressions(self) -> dict[str, Any]:
        """SX expressions ``x``, ``p``, ``f``, ``g`` of the NLP.

        Rebuilt from the functions when the NLP came from the cache.
        """
        if not self.symbols:
            x = ca.SX.sym("x", self.n)
            p = ca.SX.sym("p", len(self.params))
            if self.backend == "c" and "fn_f" not in self.sx_functions:
                for name in ("fn_f", "fn_g"):  # from the cache entry's serialized SX
                    self.sx_functions[name] = ca.Function.load(
                        str(self.cache_entry / f"{name}.casadi"))
            fn_f = self.sx_functions.get("fn_f", self.fn_f)
            fn_g = self.sx_functions.get("fn_g", self.fn_g)
            self.symbols = {"x": x, "p": p, "f": fn_f(x, p), "g": fn_g(x, p)}
        return self.symbols

    @property
    def n(self) -> int:
        """Number of variables."""
        return len(self.variables)

    @property
    def m(self) -> int:
        """Number of constraints."""
        return len(self.constraints)

    def param_values(self) -> np.ndarray:
        """Current values of the parameters, read from the Pyomo model."""
        return np.array([float(pyo.value(p)) for p in self.params])

    def primal_values(self) -> np.ndarray:
        """Current values of the variables (NaN where unset)."""
        return np.array([np.nan if v.value is None else float(v.value) for v in self.variables])

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Current variable bounds (infinite where absent)."""
        lb = np.array([-np.inf if v.lb is None else float(v.lb) for v in self.variables])
        ub = np.array([np.inf if v.ub is None else float(v.ub) for v in self.variables])
        return lb, ub

    def constraint_bounds(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constraint bounds at parameters ``p``."""
        lbg, ubg = self.fn_bounds(p)
        return np.asarray(lbg).ravel(), np.asarray(ubg).ravel()


def compile_model(model: pyo.ConcreteModel) -> CompiledNLP:
    """Compile the active objective and constraints of ``model``.

    Raises:
        CompileError: For an unsupported expression, no or several active objectives.
    """
    t0 = time.perf_counter()
    c = PyomoCompiler()
    objectives = list(model.component_data_objects(pyo.Objective, active=True))
    if len(objectives) != 1:
        raise CompileError(f"model must have exactly one active objective, has {len(objectives)}")
    obj = objectives[0]
    sense = 1.0 if obj.sense == pyo.minimize else -1.0
    f = sense * c.to_sx(obj.expr)
    cons, bodies, lows, ups = [], [], [], []
    for con in model.component_data_objects(pyo.Constraint, active=True):
        body = c.to_sx(con.body)
        lo, up = c.to_sx(con.lower), c.to_sx(con.upper)
        cons.append(con)
        bodies.append(body)
        lows.append(-math.inf if lo is None else lo)
        ups.append(math.inf if up is None else up)
    x = ca.vertcat(*c.x_syms) if c.x_syms else ca.SX(0, 1)
    p = ca.vertcat(*c.p_syms) if c.p_syms else ca.SX(0, 1)
    g = ca.vertcat(*bodies) if bodies else ca.SX(0, 1)
    f = ca.SX(f)
    lam = ca.SX.sym("lam", g.shape[0])
    sigma = ca.SX.sym("sigma")
    J = ca.jacobian(g, x)
    grad = ca.gradient(f, x)
    H = ca.tril(ca.hessian(sigma * f + ca.dot(lam, g), x)[0])
    jr, jc = J.sparsity().get_triplet()
    hr, hc = H.sparsity().get_triplet()
    opts: dict[str, Any] = {}
    nlp = CompiledNLP(
        variables=c.vars,
        constraints=cons,
        params=c.params,
        objective=obj,
        sense=sense,
        fn_f=ca.Function("f", [x, p], [f], opts),
        fn_grad=ca.Function("grad_f", [x, p], [grad], opts),
        fn_g=ca.Function("g", [x, p], [g], opts),
        fn_jac=ca.Function("jac_g", [x, p], [J.nz[:]], opts),
        fn_hess=ca.Function("hess_l", [x, p, sigma, lam], [H.nz[:]], opts),
        fn_bounds=ca.Function("bounds", [p], [ca.vertcat(*lows), ca.vertcat(*ups)]),
        jac_rows=np.asarray(jr, dtype=np.int32),
        jac_cols=np.asarray(jc, dtype=np.int32),
        hess_rows=np.asarray(hr, dtype=np.int32),
        hess_cols=np.asarray(hc, dtype=np.int32),
        compile_s=0.0,
        symbols={"x": x, "p": p, "f": f, "g": g},
    )
    nlp.read_scaling(model)
    nlp.compile_s = time.perf_counter() - t0
    return nlp
