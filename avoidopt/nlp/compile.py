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
import sys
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
from pyomo.core.kernel.parameter import IParameter

from avoidopt.errors import CompileError
from avoidopt.nlp.tape import KIND_CODES, UNARY, Tape, assemble
from avoidopt.nlp.template import build_functions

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
    (EXPR.InequalityExpression, "le"),
    (EXPR.RangedExpression, "range"),
    (EXPR.EqualityExpression, "eq"),
    (NamedExpressionData, "named"),
]


class Recorder:
    """Records the Pyomo expression DAG as a :class:`~avoidopt.nlp.tape.Tape`.

    References are the tape's: operations ``r >= 0``, negative leaves.

    Nodes are memoised on identity, so a shared sub-expression (a named Pyomo
    Expression, a Runge-Kutta stage feeding the continuity rows of its interval) is one
    operation.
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
        """Reference of a constant, interned by value."""
        k = self.const_index.get(value)
        if k is None:
            k = self.const_index[value] = len(self.consts)
            self.consts.append(value)
        return -(3 * k + 3)

    @staticmethod
    def _intern(node, index: dict[int, int], items: list, code: int) -> int:
        """Reference of a variable (``code`` 1) or parameter (2), numbered on first sight."""
        k = index.get(id(node))
        if k is None:
            k = index[id(node)] = len(items)
            items.append(node)
        return -(3 * k + code)

    def leaf(self, node) -> int:
        """Reference of a variable, parameter or constant leaf."""
        param = (node, self.param_index, self.params, 2)
        if node.is_variable_type():  # a VarData, or a pyomo.kernel variable
            return self._intern(*param) if node.fixed else self._intern(
                node, self.var_index, self.vars, 1)
        if isinstance(node, ParamData):
            if node.parent_component().mutable:
                return self._intern(*param)
            return self.const(float(pyo.value(node)))
        if isinstance(node, IParameter):  # a pyomo.kernel parameter: always mutable
            return self._intern(*param)
        if node.is_constant():
            return self.const(float(pyo.value(node)))
        raise CompileError(f"unsupported leaf {node!r} of type {type(node).__name__}")

    # ---- operations ----
    def _lev(self, r: int) -> int:
        return self.level[r] if r >= 0 else 0

    def emit(self, kind: str, args: tuple[int, ...], extra: Any = None) -> int:
        """Append an operation; returns its reference."""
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
            if node.is_named_expression_type():  # also pyomo.kernel's expressions
                self.dispatch[type(node)] = "named"
                return "named"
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
            if name not in UNARY:
                raise CompileError(f"unsupported function {name!r} in expression")
            return self.emit("unary", (refs[0],), name)
        if kind == "le":
            return self.emit("lt" if node.strict else "le", tuple(refs))
        if kind == "range":  # lo <= body <= up, each side strict or not
            lo_ok = self.emit("lt" if node.strict[0] else "le", (refs[0], refs[1]))
            up_ok = self.emit("lt" if node.strict[1] else "le", (refs[1], refs[2]))
            return self.emit("mul", (lo_ok, up_ok))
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

    # ---- the tape ----
    def tape(self, outputs: list[int]) -> Tape:
        """The recording as a :class:`Tape` with ``outputs``."""
        sizes = [len(a) for a in self.args]
        unary = list(UNARY)
        return Tape(
            n_vars=len(self.vars),
            n_params=len(self.params),
            consts=np.array(self.consts, dtype=float),
            kind=np.array([KIND_CODES.index(k) for k in self.kind], dtype=np.int8),
            level=np.array(self.level, dtype=np.int32),
            offsets=np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]),
            args=np.array([r for a in self.args for r in a], dtype=np.int64),
            coef=np.array([c for k, a, e in zip(self.kind, self.args, self.extra, strict=True)
                           for c in (e if k == "lin" else (0.0,) * len(a))], dtype=float),
            function=np.array([unary.index(e) if k == "unary" else -1
                               for k, e in zip(self.kind, self.extra, strict=True)],
                              dtype=np.int8),
            outputs=np.array(outputs, dtype=np.int64),
        )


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
        tape: The recorded expression tape the functions came from.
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
    tape: Tape | None = field(default=None, repr=False)
    key: str = ""
    """The structure key it was compiled or loaded under (empty when not cached)."""
    library: str = ""
    """Path of the generated C library the functions come from (backend ``c``)."""

    def variable_names(self) -> tuple[str, ...]:
        """The variables' Pyomo names, in NLP order (computed once)."""
        if getattr(self, "_names", None) is None:
            self._names = tuple(v.name for v in self.variables)
        return self._names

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

        Rebuilt from the tape when the functions came from a compiled library.
        """
        if not self.symbols:
            x, p, out = assemble(self.tape)
            self.symbols = {"x": x, "p": p, "f": self.sense * out[0], "g": out[1:1 + self.m]}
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
        return np.array([p.value for p in self.params], dtype=float)

    def primal_values(self) -> np.ndarray:
        """Current values of the variables (NaN where unset)."""
        return np.array([np.nan if v.value is None else float(v.value) for v in self.variables])

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Current variable bounds (infinite where absent)."""
        bounds = [v.bounds for v in self.variables]  # one Pyomo call per variable
        lb = np.array([-np.inf if lo is None else lo for lo, _ in bounds], dtype=float)
        ub = np.array([np.inf if up is None else up for _, up in bounds], dtype=float)
        return lb, ub

    def constraint_bounds(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constraint bounds at parameters ``p``."""
        lbg, ubg = self.fn_bounds(p)
        return np.asarray(lbg).ravel(), np.asarray(ubg).ravel()


def compile_model(model: pyo.ConcreteModel, feasibility: bool = False) -> CompiledNLP:
    """Compile the active objective and constraints of ``model``.

    Args:
        model: A Pyomo model (or block) with one active objective.
        feasibility: Accept a model without an active objective (minimise 0).

    Raises:
        CompileError: For an unsupported expression (naming the component it is in), no or
            several active objectives, or a component that has no smooth form (integer
            variables, SOS constraints, logical constraints, an undiscretised derivative).
    """
    t0 = time.perf_counter()
    refuse_nonsmooth(model)
    tape = Recorder()
    objectives = list(model.component_data_objects(pyo.Objective, active=True))
    if len(objectives) > 1 or (not objectives and not feasibility):
        names = ", ".join(o.name for o in objectives[:3])
        raise CompileError(f"model {model.name} must have exactly one active objective, has "
                           f"{len(objectives)}{': ' + names if names else ''}")
    obj = objectives[0] if objectives else None
    sense = 1.0 if obj is None or obj.sense == pyo.minimize else -1.0
    f_ref = _named(obj, tape.ref, obj.expr) if obj is not None else tape.const(0.0)
    cons, bodies, lows, ups = [], [], [], []
    for con in model.component_data_objects(pyo.Constraint, active=True):
        body, lo, up = con.body, con.lower, con.upper
        if _unbounded(lo) and _unbounded(up):
            continue  # -inf <= body <= inf constrains nothing
        tape.keep.extend((body, lo, up))
        cons.append(con)
        bodies.append(_named(con, tape.ref, body))
        lows.append(tape.const(-math.inf) if lo is None else _named(con, tape.ref, lo))
        ups.append(tape.const(math.inf) if up is None else _named(con, tape.ref, up))
    discrete = [v for v in tape.vars if not v.is_continuous()]
    if discrete:
        raise CompileError(f"{discrete[0].name} is a {discrete[0].domain} variable "
                           f"({len(discrete)} discrete in all): Ipopt solves continuous "
                           "models only (relax it, or use a MIP/MINLP solver)")
    nlp = from_tape(tape.tape([f_ref, *bodies, *lows, *ups]), tape.vars, tape.params, cons,
                    obj, sense)
    nlp.read_scaling(model)
    nlp.compile_s = time.perf_counter() - t0
    return nlp


def _unbounded(bound: Any) -> bool:
    """Whether a constraint bound is absent or a constant infinity."""
    if bound is None:
        return True
    if type(bound) in native_numeric_types or bound.is_constant():
        return math.isinf(float(pyo.value(bound)))
    return False


def _named(component: Any, ref: Any, expr: Any) -> int:
    """``ref(expr)``, a :class:`CompileError` naming ``component`` if it cannot be recorded."""
    try:
        return ref(expr)
    except CompileError as exc:
        raise CompileError(f"{component.name}: {exc}") from None


def refuse_nonsmooth(model: pyo.Block) -> None:
    """Raise :class:`CompileError` for an active component Ipopt cannot solve.

    SOS and logical constraints, disjunctions (``pyomo.gdp``) and derivatives that were
    never discretised (``pyomo.dae``) have no smooth form an NLP could carry; solving
    without them would silently answer another problem.
    """
    ctypes: list[tuple[Any, str]] = [
        (pyo.SOSConstraint, "an SOS constraint: Ipopt has no SOS; use a MIP solver"),
        (pyo.LogicalConstraint, "a logical constraint: transform it (core.logical_to_linear) "
         "and use a MIP solver"),
    ]
    if "pyomo.gdp" in sys.modules:
        from pyomo.gdp import Disjunct, Disjunction  # loaded already: the model uses it

        reason = "a disjunction: transform it (gdp.bigm or gdp.hull) and use a MIP solver"
        ctypes += [(Disjunction, reason), (Disjunct, reason)]
    if "pyomo.dae" in sys.modules:
        from pyomo.dae import DerivativeVar  # loaded already: the model uses it

        ctypes.append((DerivativeVar, "a derivative that was not discretised: apply "
                       "TransformationFactory('dae.collocation') or 'dae.finite_difference' "
                       "first"))
    for ctype, reason in ctypes:
        for component in model.component_objects(ctype, active=True, descend_into=True):
            raise CompileError(f"{component.name} is {reason}")


def from_tape(tape: Tape, variables: list[VarData], params: list[Any],
              constraints: list[Any], objective: Any, sense: float) -> CompiledNLP:
    """The NLP of a tape whose outputs are ``f``, the bodies, lower and upper bounds.

    The objective, constraints and their derivatives come from templates
    (:mod:`avoidopt.nlp.template`); the bounds, which depend on parameters only, from
    the flat SX of their part of the tape.
    """
    m = len(constraints)
    fns = build_functions(tape, len(variables), len(params), m, sense)
    return CompiledNLP(
        variables=variables,
        constraints=constraints,
        params=params,
        objective=objective,
        sense=sense,
        fn_bounds=bounds_function(tape, m),
        compile_s=0.0,
        tape=tape,
        **fns,
    )


def bounds_function(tape: Tape, m: int) -> ca.Function:
    """``bounds(p) -> (lbg, ubg)`` from the flat SX of the bound outputs of the tape."""
    _, p, bounds = assemble(tape, tape.outputs[1 + m:])
    lower, upper = (bounds[:m], bounds[m:]) if m else (ca.SX(0, 1), ca.SX(0, 1))
    return ca.Function("bounds", [p], [lower, upper])
