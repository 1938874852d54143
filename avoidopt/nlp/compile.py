"""Compile an active Pyomo model into an NLP with exact sparse derivatives (CasADi SX).

One memoised, iterative walk over the objective and the active constraints records every
Pyomo expression node once (shared sub-expressions stay shared) on a flat tape of
operations; variables become the NLP's unknowns, mutable parameters and fixed variables
become NLP parameters. The tape is then turned into CasADi SX level by level, one vector
operation per kind and level, instead of one Python call per node. CasADi produces the
gradient, the sparse constraint Jacobian and the lower triangle of the Lagrangian Hessian.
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
from pyomo.core.base.expression import NamedExpressionData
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
_BINARY = {"mul": ca.times, "div": ca.rdivide, "pow": ca.power, "max": ca.fmax,
           "min": ca.fmin}

# Pyomo node type -> tape operation (subclasses before their bases)
_KINDS = [
    (EXPR.MonomialTermExpression, "monomial"),
    (EXPR.SumExpressionBase, "sum"),
    (EXPR.NegationExpression, "neg"),
    (EXPR.ProductExpression, "mul"),
    (EXPR.DivisionExpression, "div"),
    (EXPR.PowExpression, "pow"),
    (EXPR.AbsExpression, "abs"),
    (EXPR.UnaryFunctionExpression, "unary"),
    (EXPR.Expr_ifExpression, "if"),
    (EXPR.MaxExpression, "max"),
    (EXPR.MinExpression, "min"),
    (NamedExpressionData, "named"),
]


class _Tape:
    """The Pyomo expression DAG as a flat list of operations on integer references.

    A reference ``r >= 0`` is operation ``r``; leaves are negative: variable ``k`` is
    ``-(3k + 1)``, parameter ``k`` is ``-(3k + 2)`` and constant ``k`` is ``-(3k + 3)``.
    Every operation has a level, one more than its deepest operand (leaves are level 0),
    so all operations of one level can be evaluated together.

    Nodes are memoised on identity, so a shared sub-expression (a named Pyomo
    Expression, one RK4 stage feeding eight continuity rows) is one operation.
    """

    def __init__(self) -> None:
        self.memo: dict[int, int] = {}
        self.keep: list[Any] = []  # keeps visited nodes alive so ids stay unique
        self.var_index: dict[int, int] = {}
        self.vars: list[VarData] = []
        self.param_index: dict[int, int] = {}
        self.params: list[Any] = []
        self.const_index: dict[float, int] = {}
        self.consts: list[float] = []
        self.kind: list[str] = []
        self.args: list[tuple[int, ...]] = []
        self.extra: list[Any] = []
        self.level: list[int] = []
        self.dispatch: dict[type, str] = {}

    # ---- leaves ----
    def const(self, value: float) -> int:
        k = self.const_index.get(value)
        if k is None:
            k = self.const_index[value] = len(self.consts)
            self.consts.append(value)
        return -(3 * k + 3)

    def _var(self, node) -> int:
        k = self.var_index.get(id(node))
        if k is None:
            k = self.var_index[id(node)] = len(self.vars)
            self.vars.append(node)
        return -(3 * k + 1)

    def _param(self, node) -> int:
        k = self.param_index.get(id(node))
        if k is None:
            k = self.param_index[id(node)] = len(self.params)
            self.params.append(node)
        return -(3 * k + 2)

    def leaf(self, node) -> int:
        """Reference of a variable, parameter or constant leaf."""
        if isinstance(node, VarData):
            return self._param(node) if node.fixed else self._var(node)
        if isinstance(node, ParamData) and node.parent_component().mutable:
            return self._param(node)
        if node.is_constant() or isinstance(node, ParamData):
            return self.const(float(pyo.value(node)))
        raise CompileError(f"unsupported leaf {node!r} of type {type(node).__name__}")

    # ---- operations ----
    def _lev(self, r: int) -> int:
        return self.level[r] if r >= 0 else 0

    def emit(self, kind: str, args: tuple[int, ...], extra: Any = None) -> int:
        self.kind.append(kind)
        self.args.append(args)
        self.extra.append(extra)
        self.level.append(1 + max(map(self._lev, args)) if args else 1)
        return len(self.kind) - 1

    def _linear(self, terms: list[tuple[float, int]]) -> int:
        merged: dict[int, float] = {}
        for coef, r in terms:
            merged[r] = merged.get(r, 0.0) + coef
        refs = tuple(merged)
        return self.emit("lin", refs, tuple(merged[r] for r in refs))

    def _kind_of(self, node) -> str:
        kind = self.dispatch.get(type(node))
        if kind is None:
            for base, k in _KINDS:
                if isinstance(node, base):
                    kind = k
                    break
            else:
                raise CompileError(f"unsupported Pyomo expression type {type(node).__name__}")
            self.dispatch[type(node)] = kind
        return kind

    def _operation(self, node, refs: list[int]) -> int:
        kind = self._kind_of(node)
        if kind == "named":
            return refs[0]
        if kind == "sum":
            return self._linear([(1.0, r) for r in refs])
        if kind == "neg":
            return self._linear([(-1.0, refs[0])])
        if kind == "monomial":
            coef = node.args[0]
            if type(coef) in native_numeric_types:
                return self._linear([(float(coef), refs[1])])
            return self.emit("mul", (refs[0], refs[1]))
        if kind == "pow":
            exponent = node.args[1]
            if type(exponent) in native_numeric_types and float(exponent) == 2.0:
                return self.emit("mul", (refs[0], refs[0]))
            return self.emit("pow", (refs[0], refs[1]))
        if kind == "unary":
            name = node.getname()
            if name not in _UNARY:
                raise CompileError(f"unsupported function {name!r} in expression")
            return self.emit("unary", (refs[0],), name)
        if kind in ("max", "min"):
            out = refs[0]
            for r in refs[1:]:
                out = self.emit(kind, (out, r))
            return out
        return self.emit(kind, tuple(refs))

    def ref(self, root) -> int:
        """Reference of a Pyomo expression, number or leaf (walked once, iteratively)."""
        if type(root) in native_numeric_types:
            return self.const(float(root))
        memo = self.memo
        hit = memo.get(id(root))
        if hit is not None:
            return hit
        native, keep, const = native_numeric_types, self.keep, self.const
        stack: list[tuple[Any, Any]] = [(root, None)]  # (node, its args once expanded)
        while stack:
            node, args = stack.pop()
            key = id(node)
            if key in memo:
                continue
            if args is None:
                if not node.is_expression_type():
                    memo[key] = self.leaf(node)
                    keep.append(node)
                    continue
                args = node.args
                pending = [a for a in args if type(a) not in native and id(a) not in memo]
                if pending:
                    stack.append((node, args))
                    stack.extend((a, None) for a in reversed(pending))
                    continue
            refs = [const(float(a)) if type(a) in native else memo[id(a)] for a in args]
            memo[key] = self._operation(node, refs)
            keep.append(node)
        return memo[id(root)]

    # ---- evaluation ----
    def assemble(self, outputs: list[int]) -> tuple[ca.SX, ca.SX, ca.SX]:
        """SX of the outputs, built level by level with one vector operation per kind.

        Returns ``(x, p, outputs)``. A scalar SX operation from Python costs tens of
        microseconds, so translating node by node dominated the compile; here each level
        costs a handful of calls whatever its width.
        """
        x = ca.SX.sym("x", len(self.vars))
        p = ca.SX.sym("p", len(self.params))
        n_x, n_p, n_c = len(self.vars), len(self.params), len(self.consts)
        base = n_x + n_p + n_c
        # one slot per leaf and operation; each level's results are written into their
        # slots, so the vector never has to be rebuilt
        work = ca.vertcat(x, p, ca.DM(self.consts), ca.SX.zeros(len(self.kind)))

        def pos(r: int) -> int:
            if r >= 0:
                return base + r
            k, leaf = divmod(-r - 1, 3)
            return k if leaf == 0 else n_x + k if leaf == 1 else n_x + n_p + k

        by_level: dict[int, dict[Any, list[int]]] = {}
        for op, (kind, level) in enumerate(zip(self.kind, self.level, strict=True)):
            group = (kind, self.extra[op]) if kind == "unary" else kind
            by_level.setdefault(level, {}).setdefault(group, []).append(op)
        size = work.shape[0]
        for level in sorted(by_level):
            for group, ops in by_level[level].items():
                kind = group[0] if isinstance(group, tuple) else group
                cols = [[pos(r) for r in self.args[op]] for op in ops]
                if kind == "lin":
                    rows = [i for i, c in enumerate(cols) for _ in c]
                    vals = [v for op in ops for v in self.extra[op]]
                    flat = [j for c in cols for j in c]
                    piece = ca.mtimes(ca.DM.triplet(rows, flat, vals, len(ops), size), work)
                else:
                    operands = [work[[c[k] for c in cols]] for k in range(len(cols[0]))]
                    if kind == "unary":
                        piece = _UNARY[group[1]](operands[0])
                    elif kind == "abs":
                        piece = ca.fabs(operands[0])
                    elif kind == "if":
                        piece = ca.if_else(*operands)
                    else:
                        piece = _BINARY[kind](*operands)
                work[[base + op for op in ops]] = piece
        out = work[[pos(r) for r in outputs]] if outputs else ca.SX(0, 1)
        return x, p, out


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
    tape = _Tape()
    objectives = list(model.component_data_objects(pyo.Objective, active=True))
    if len(objectives) != 1:
        raise CompileError(f"model must have exactly one active objective, has {len(objectives)}")
    obj = objectives[0]
    sense = 1.0 if obj.sense == pyo.minimize else -1.0
    f_ref = tape.ref(obj.expr)
    cons, bodies, lows, ups = [], [], [], []
    inf = tape.const(math.inf)
    for con in model.component_data_objects(pyo.Constraint, active=True):
        body, lo, up = con.body, con.lower, con.upper
        tape.keep.extend((body, lo, up))
        cons.append(con)
        bodies.append(tape.ref(body))
        lows.append(tape.const(-math.inf) if lo is None else tape.ref(lo))
        ups.append(inf if up is None else tape.ref(up))
    m = len(cons)
    x, p, out = tape.assemble([f_ref, *bodies, *lows, *ups])
    f = sense * out[0]
    g = out[1:1 + m] if m else ca.SX(0, 1)
    lower, upper = (out[1 + m:1 + 2 * m], out[1 + 2 * m:]) if m else (ca.SX(0, 1), ca.SX(0, 1))
    lam = ca.SX.sym("lam", g.shape[0])
    sigma = ca.SX.sym("sigma")
    J = ca.jacobian(g, x)
    grad = ca.gradient(f, x)
    H = ca.tril(ca.hessian(sigma * f + ca.dot(lam, g), x)[0])
    jr, jc = J.sparsity().get_triplet()
    hr, hc = H.sparsity().get_triplet()
    opts: dict[str, Any] = {}
    nlp = CompiledNLP(
        variables=tape.vars,
        constraints=cons,
        params=tape.params,
        objective=obj,
        sense=sense,
        fn_f=ca.Function("f", [x, p], [f], opts),
        fn_grad=ca.Function("grad_f", [x, p], [grad], opts),
        fn_g=ca.Function("g", [x, p], [g], opts),
        fn_jac=ca.Function("jac_g", [x, p], [J.nz[:]], opts),
        fn_hess=ca.Function("hess_l", [x, p, sigma, lam], [H.nz[:]], opts),
        fn_bounds=ca.Function("bounds", [p], [lower, upper]),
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
