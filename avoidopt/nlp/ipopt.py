"""Drive Ipopt (through cyipopt) on a :class:`CompiledNLP` and load the answer into Pyomo."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pyomo.environ as pyo

from avoidopt.errors import InputError, Problem
from avoidopt.limits import check_memory, ipopt_running
from avoidopt.nlp import native
from avoidopt.nlp.compile import CompiledNLP
from avoidopt.nlp.library import load_cyipopt, set_option
from avoidopt.nlp.reduced import expand, reduce_problem
from avoidopt.nlp.status import ERROR, Termination, from_ipopt

cyipopt = load_cyipopt()  # bound to the Ipopt build $AVOIDOPT_IPOPT chooses

DEFAULT_OPTIONS: dict[str, str | int | float] = {
    "tol": 1e-6,
    # the certificate checks every equality (the dynamics) to 1e-6 of max(1, |value|)
    # unscaled: Ipopt's own stopping test asks the same (its default 1e-4 let a plan end
    # 6.8 um off its dynamics at |y| < 1 m, a certificate failure)
    "constr_viol_tol": 1e-6,
    # a NaN or an infinity in a derivative is Ipopt's "invalid number" status, not
    # MUMPS's segmentation fault (y / x == 1 at x = 0 was exit 139, both front ends); a
    # pass over each matrix, against a factorisation of it
    "check_derivatives_for_naninf": "yes",
    "max_iter": 500,
    "print_level": 0,
    "sb": "yes",
    # each choice below won a sweep with `avoidopt bench` on the shipped scenarios; the
    # README's "Ipopt options" table has the figures
    # adaptive barrier (quality-function oracle): fewest iterations
    "mu_strategy": "adaptive",
    # MUMPS without its own scaling: same iterations, less time (Ipopt's gradient-based
    # NLP scaling stays on)
    "mumps_scaling": 0,
    # iterative refinement only when the residual asks for it (Ipopt still refines above
    # residual_ratio_max): same iterations, fewer MUMPS back-solves
    "min_refinement_steps": 0,
    # MUMPS's approximate minimum degree ordering (AMD). QAMD (6) was chosen on
    # 2026-12-16 for 5 fewer iterations on hemisphere-cylinder; today every ordering gives
    # the shipped scenarios the same iterations and objectives, and on the district's
    # 8,883-variable model QAMD's iterations cost 78 ms against AMD's 48 (METIS 48;
    # urban 14.5 / 14.0, city-block 16.8 / 11.0; median of 3 runs of 40 iterations,
    # 2026-12-24). The 200 trap first solves of 2026-12-17: 68.2 s QAMD, 65.7 s AMD,
    # the same 162 converged
    "mumps_pivot_order": 0,
    # the adaptive barrier's floor at 1e-9 instead of Ipopt's 1e-11 (still 90x below the
    # 1e-6 / 11 our tolerance needs): a barrier near 1e-10 leaves the KKT matrix so
    # ill-conditioned that MUMPS delays pivots and each factorisation costs more.
    # City-block: 50 iterations both, 432 -> 286 ms; 63 shipped and perturbed problems:
    # 5.39 -> 5.12 s, iterations mean 24.0 -> 23.7, the same minima; trap campaign
    # sample: the same tails (README, "Ipopt options")
    "mu_min": 1e-9,
    # the starting point pushed 0.05 inside its bounds instead of Ipopt's 0.01: the node
    # duals start at zero, on the bounds of their polar coordinates, and a start 0.01 from
    # them leaves the first steps tiny. 63 shipped and perturbed problems: 4.93 -> 3.60 s,
    # iterations mean 23.7 -> 18.9, max 184 -> 43 (0.02 / 0.03 / 0.07: 4.28 / 4.00 /
    # 3.46 s); city-block 50 -> 30; trap campaign sample (320 episodes a side): the same
    # safety, no late solve, solve p95 0.111 -> 0.109 s (README, "Ipopt options")
    "bound_push": 0.05,
    "bound_frac": 0.05,
}
"""avoidopt's Ipopt defaults (scenario ``solver.ipopt`` overrides them)."""

_INF = 1e20


@dataclass
class IpoptResult:
    """Outcome of one Ipopt run.

    Attributes:
        status: Why Ipopt stopped (:class:`~avoidopt.nlp.status.Termination`).
        ipopt_status: Ipopt's return code.
        message: Ipopt's status message.
        iterations: Ipopt iterations.
        objective: Final objective value.
        x: Final primal point.
        mult_g: Constraint multipliers (Ipopt sign convention, L = f + mult_g^T g).
        mult_x_L, mult_x_U: Bound multipliers.
        solve_s: Wall-clock seconds of the Ipopt call.
        callback_s: Seconds spent inside the evaluation callbacks.
        callback_calls: Number of callback invocations by kind.
    """

    status: Termination
    ipopt_status: int
    message: str
    iterations: int
    objective: float
    x: np.ndarray
    mult_g: np.ndarray
    mult_x_L: np.ndarray
    mult_x_U: np.ndarray
    solve_s: float
    callback_s: float
    callback_calls: dict[str, int] = field(default_factory=dict)
    frontend: str = "cyipopt"
    """Which front end called Ipopt: ``cyipopt`` or ``c`` (:mod:`avoidopt.nlp.native`)."""


class _Evaluator:
    """One compiled function bound to fixed numpy input and output buffers.

    No per-call conversion: write the inputs in place, trigger, read ``out``.
    """

    def __init__(self, fn, inputs: list[np.ndarray]):
        self.out = np.zeros(fn.nnz_out(0))
        self.inputs = inputs  # keep the buffers alive
        self.buf, self.trigger = fn.buffer()
        for k, a in enumerate(inputs):
            self.buf.set_arg(k, memoryview(a))
        self.buf.set_res(0, memoryview(self.out))


class _Callbacks:
    """The cyipopt problem object.

    Ipopt's x is copied into one buffer; the compiled functions write their results into
    preallocated arrays.
    """

    def __init__(self, nlp: CompiledNLP, p: np.ndarray, stop: np.ndarray | None = None):
        self.iterations = 0
        self.stop = stop
        self.callback_s = 0.0
        self.calls = {"f": 0, "grad": 0, "g": 0, "jac": 0, "hess": 0}
        self.x = np.zeros(nlp.n)
        self.p = np.ascontiguousarray(p, dtype=float)
        self.sigma = np.zeros(1)
        self.lam = np.zeros(nlp.m)
        xp = [self.x, self.p]
        self.ev = {"f": _Evaluator(nlp.fn_f, xp), "grad": _Evaluator(nlp.fn_grad, xp),
                   "g": _Evaluator(nlp.fn_g, xp), "jac": _Evaluator(nlp.fn_jac, xp),
                   "hess": _Evaluator(nlp.fn_hess, [self.x, self.p, self.sigma, self.lam])}
        self._jac_structure = (nlp.jac_rows, nlp.jac_cols)
        self._hess_structure = (nlp.hess_rows, nlp.hess_cols)

    def _eval(self, kind: str, x: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        self.x[:] = x
        ev = self.ev[kind]
        ev.trigger()
        self.callback_s += time.perf_counter() - t
        self.calls[kind] += 1
        return ev.out

    def objective(self, x):
        return float(self._eval("f", x)[0])

    def gradient(self, x):
        return self._eval("grad", x)

    def constraints(self, x):
        return self._eval("g", x)

    def jacobian(self, x):
        return self._eval("jac", x)

    def jacobianstructure(self):
        return self._jac_structure

    def hessian(self, x, lagrange, obj_factor):
        self.sigma[0] = obj_factor
        self.lam[:] = lagrange
        return self._eval("hess", x)

    def hessianstructure(self):
        return self._hess_structure

    def intermediate(self, alg_mod, iter_count, *args):
        self.iterations = int(iter_count)
        return self.stop is None or not self.stop[0]  # False: Ipopt's user stop


def _add_option(problem, name: str, value: str | int | float) -> bool:
    """Set one option through cyipopt; False where Ipopt rejects the option or its value."""
    try:
        problem.add_option(name, value)
    except TypeError:
        return False
    return True


def solve_nlp(
    nlp: CompiledNLP,
    x0: np.ndarray | None = None,
    options: dict[str, str | int | float] | None = None,
    mult_g: np.ndarray | None = None,
    mult_x_L: np.ndarray | None = None,
    mult_x_U: np.ndarray | None = None,
    option_source: str = "<options>",
    defaults: dict[str, str | int | float] | None = None,
    frontend: str | None = None,
    stop: np.ndarray | None = None,
    fixed: np.ndarray | None = None,
    free: np.ndarray | None = None,
) -> IpoptResult:
    """Solve the compiled NLP with the current Pyomo parameter values.

    Args:
        nlp: The compiled NLP.
        x0: Initial point (default: the Pyomo variables' current values, 0 where unset).
        options: Ipopt options on top of :data:`DEFAULT_OPTIONS`.
        mult_g: Initial constraint multipliers (for ``warm_start_init_point``).
        mult_x_L: Initial lower-bound multipliers.
        mult_x_U: Initial upper-bound multipliers.
        option_source: File named in errors about bad options.
        defaults: Options under ``options`` (default :data:`DEFAULT_OPTIONS`).
        frontend: ``cyipopt`` or ``c`` (:mod:`avoidopt.nlp.native`; cyipopt where it
            cannot run); None: ``$AVOIDOPT_FRONTEND``, else ``cyipopt``.
        stop: A C ``int`` array (shared with another thread or process): once its first
            entry is nonzero, Ipopt stops at its next iteration (status ``stopped``).
        fixed: Variables (positions) held at 0 for this solve (bounds and start).
        free: Rows (positions) left without bounds for this solve.

    Raises:
        InputError: For an Ipopt option it rejects.
    """
    p = nlp.param_values()
    lbx, ubx = nlp.variable_bounds()
    lbg, ubg = nlp.constraint_bounds(p)
    if x0 is None:
        x0 = np.nan_to_num(nlp.primal_values(), nan=0.0)
    if fixed is not None and len(fixed):
        lbx, ubx, x0 = lbx.copy(), ubx.copy(), np.array(x0, dtype=float)
        lbx[fixed] = ubx[fixed] = x0[fixed] = 0.0
    if free is not None and len(free):
        lbg, ubg = lbg.copy(), ubg.copy()
        lbg[free], ubg[free] = -np.inf, np.inf
    bounds = tuple(np.clip(b, -_INF, _INF) for b in (lbx, ubx, lbg, ubg))
    merged = {**(DEFAULT_OPTIONS if defaults is None else defaults), **(options or {})}
    scaling = nlp.x_scaling is not None and "nlp_scaling_method" not in (options or {})
    if scaling:
        # the model's scaling_factor suffix, as Pyomo's own Ipopt interface would pass it
        merged["nlp_scaling_method"] = "user-scaling"
    warm = {k: np.asarray(v, dtype=float) for k, v in
            (("mult_g", mult_g), ("mult_x_L", mult_x_L), ("mult_x_U", mult_x_U))
            if v is not None}
    check_memory(len(nlp.jac_rows) + len(nlp.hess_rows))
    if native.requested(frontend) == "c" and not native.unavailable(nlp):
        return _solve_native(nlp, p, np.asarray(x0, dtype=float), bounds, merged, scaling,
                             warm, option_source, stop)
    cb = _Callbacks(nlp, p, stop)
    x0 = np.asarray(x0, dtype=float)
    # the fixed variables and free rows out of what cyipopt sees (nlp.reduced)
    obj, keep_x, keep_g, warm = reduce_problem(cb, nlp, x0, fixed, free, warm)
    problem = cyipopt.Problem(n=len(keep_x), m=len(keep_g), problem_obj=obj,
                              lb=bounds[0][keep_x], ub=bounds[1][keep_x],
                              cl=bounds[2][keep_g], cu=bounds[3][keep_g])
    if scaling:
        problem.set_problem_scaling(obj_scaling=nlp.obj_scaling,
                                    x_scaling=np.asarray(nlp.x_scaling)[keep_x],
                                    g_scaling=np.asarray(nlp.g_scaling)[keep_g])
    bad = []
    for name, value in merged.items():
        add = partial(_add_option, problem, name)  # cyipopt picks the kind by type
        why = set_option(name, value, add, add, add)
        if why is not None:
            bad.append(Problem(option_source, f"solver.ipopt.{name}",
                               f"Ipopt rejects option {name}={value!r}: {why}"))
    if bad:
        raise InputError(bad)
    t = time.perf_counter()
    try:
        names = {"mult_g": "lagrange", "mult_x_L": "zl", "mult_x_U": "zu"}
        with ipopt_running():
            x, info = problem.solve(x0[keep_x], **{names[k]: v for k, v in warm.items()})
    except Exception as exc:  # an exception inside a callback or cyipopt itself
        elapsed = time.perf_counter() - t
        return IpoptResult(ERROR, -101, f"{type(exc).__name__}: {exc}", cb.iterations, np.nan,
                           x0, np.zeros(nlp.m), np.zeros(nlp.n),
                           np.zeros(nlp.n), elapsed, cb.callback_s, cb.calls)
    x = expand(keep_x, x, x0)
    zeros_g, zeros_x = np.zeros(nlp.m), np.zeros(nlp.n)
    info = {**info, "mult_g": expand(keep_g, info["mult_g"], zeros_g),
            "mult_x_L": expand(keep_x, info["mult_x_L"], zeros_x),
            "mult_x_U": expand(keep_x, info["mult_x_U"], zeros_x)}
    elapsed = time.perf_counter() - t
    message = info["status_msg"]
    if isinstance(message, bytes):
        message = message.decode()
    if int(info["status"]) == INVALID_NUMBER:
        message = f"{message} {invalid_at(nlp, x0, p)}"
    return IpoptResult(
        status=from_ipopt(info["status"]),
        ipopt_status=int(info["status"]),
        message=str(message),
        iterations=cb.iterations,
        objective=float(info["obj_val"]) * nlp.sense,
        x=np.asarray(x, dtype=float),
        mult_g=np.asarray(info["mult_g"], dtype=float),
        mult_x_L=np.asarray(info["mult_x_L"], dtype=float),
        mult_x_U=np.asarray(info["mult_x_U"], dtype=float),
        solve_s=elapsed,
        callback_s=cb.callback_s,
        callback_calls=cb.calls,
    )


INVALID_NUMBER = -13
"""Ipopt's ``Invalid_Number_Detected``."""


def invalid_at(nlp: CompiledNLP, x: np.ndarray, p: np.ndarray) -> str:
    """Which value is not a finite number at the start point ``x`` (one sentence).

    Ipopt's own message names none: the objective, a constraint, or a derivative of one
    with respect to a variable, by their Pyomo names.
    """
    f = np.asarray(nlp.fn_f(x, p), float).ravel()
    if not np.all(np.isfinite(f)):
        return f"At the start point the objective is {f[0]}."
    g = np.asarray(nlp.fn_g(x, p), float).ravel()
    for i in np.flatnonzero(~np.isfinite(g))[:1]:
        return f"At the start point constraint {nlp.constraints[i].name} is {g[i]}."
    grad = np.asarray(nlp.fn_grad(x, p), float).ravel()
    for j in np.flatnonzero(~np.isfinite(grad))[:1]:
        return (f"At the start point the objective's derivative with respect to "
                f"{nlp.variables[j].name} is {grad[j]}.")
    jac = np.asarray(nlp.fn_jac(x, p), float).ravel()
    for k in np.flatnonzero(~np.isfinite(jac))[:1]:
        return (f"At the start point the derivative of constraint "
                f"{nlp.constraints[nlp.jac_rows[k]].name} with respect to "
                f"{nlp.variables[nlp.jac_cols[k]].name} is {jac[k]}.")
    return "The start point's values and first derivatives are finite: it arose later."


def _solve_native(nlp: CompiledNLP, p: np.ndarray, x0: np.ndarray,
                  bounds: tuple[np.ndarray, ...], options: dict[str, str | int | float],
                  scaling: bool, warm: dict[str, np.ndarray], option_source: str,
                  stop: np.ndarray | None = None) -> IpoptResult:
    """:func:`solve_nlp` through Ipopt's C interface and the glue library.

    Its ``solve_s`` includes creating the Ipopt problem and setting its options (well under
    a millisecond), which the cyipopt path's leaves out: the comparison leans against it.
    """
    t = time.perf_counter()
    with ipopt_running():
        ans = native.solve(nlp, p, x0, bounds, options, scaling, warm, stop)
    elapsed = time.perf_counter() - t
    if ans.rejected:
        raise InputError([Problem(option_source, f"solver.ipopt.{name}",
                                  f"Ipopt rejects option {name}={options[name]!r}: {why}")
                          for name, why in ans.rejected.items()])
    message = native.status_message(ans.status)
    if ans.status == INVALID_NUMBER:
        message = f"{message} {invalid_at(nlp, x0, p)}"
    return IpoptResult(
        status=from_ipopt(ans.status), ipopt_status=ans.status,
        message=message, iterations=ans.iterations,
        objective=ans.objective * nlp.sense, x=ans.x, mult_g=ans.mult_g,
        mult_x_L=ans.mult_x_L, mult_x_U=ans.mult_x_U, solve_s=elapsed,
        callback_s=ans.eval_s, callback_calls=ans.calls, frontend="c")


def load_into_model(model: pyo.ConcreteModel, nlp: CompiledNLP, result: IpoptResult,
                    values: bool = True, multipliers: bool = True) -> None:
    """Write primal values and multipliers back into the Pyomo model.

    Constraint multipliers go to the IMPORT suffix ``model.dual``; bound multipliers to
    ``model.ipopt_zL_out`` and ``model.ipopt_zU_out``, as after Pyomo's own Ipopt interface.
    ``values`` or ``multipliers`` false leaves that part out; without multipliers the
    suffixes are emptied (no stale entries of another solve).
    """
    if values:
        for v, val in zip(nlp.variables, result.x, strict=True):
            v.set_value(float(val), skip_validation=True)
    for name in ("dual", "ipopt_zL_out", "ipopt_zU_out"):
        if not hasattr(model, name):
            model.add_component(name, pyo.Suffix(direction=pyo.Suffix.IMPORT))
    model.dual.clear()
    model.ipopt_zL_out.clear()
    model.ipopt_zU_out.clear()
    if not multipliers:
        return
    for con, lam in zip(nlp.constraints, result.mult_g, strict=True):
        model.dual[con] = float(lam)
    for v, zl, zu in zip(nlp.variables, result.mult_x_L, result.mult_x_U, strict=True):
        model.ipopt_zL_out[v] = float(zl)
        model.ipopt_zU_out[v] = -float(zu)
