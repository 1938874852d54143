"""avoidopt's compiler as a Pyomo solver: ``pyo.SolverFactory('avoidopt')``.

Any continuous Pyomo model (LP, QP, NLP; blocks, ``Expression``, mutable ``Param``, fixed
variables, a ``pyomo.dae`` model after discretisation, ``pyomo.kernel`` blocks) is
compiled to CasADi derivatives (:mod:`avoidopt.nlp.compile`) and solved by Ipopt through
cyipopt: no ASL library, no ``ipopt`` executable. It follows Pyomo's solver conventions::

    opt = pyo.SolverFactory("avoidopt")
    results = opt.solve(model, tee=False, options={"tol": 1e-8}, timelimit=10)
    results.solver.termination_condition      # optimal, infeasible, unbounded, ...

Primal values are loaded into the model (``load_solutions=True``); the IMPORT suffixes
the model declares are filled: ``dual`` (Pyomo's sign convention: the derivative of the
optimal objective with respect to the constraint's bound, for minimise and maximise),
``rc`` (reduced costs), ``ipopt_zL_out`` and ``ipopt_zU_out`` (bound multipliers, as
Pyomo's Ipopt interface reports them).

The compiled NLP is kept: solving the same model again, after changing mutable parameters,
variable bounds, fixed values or starting points, reuses it (``set_instance(model)`` then
``solve()`` is the persistent-solver spelling). A structural change (constraints,
objectives, expressions, variables, fixed flags) is detected and recompiled.

Registration needs only ``pyomo.opt``; CasADi, cyipopt and the compiler load at the first
solve.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
from typing import Any

from pyomo.opt import (
    SolverFactory,
    SolverResults,
    SolverStatus,
    TerminationCondition,
)
from pyomo.opt.results.solution import Solution, SolutionStatus

from avoidopt._version import __version__

TC = TerminationCondition
_LOG = logging.getLogger("avoidopt.pyomo_solver")

IPOPT_TERMINATION: dict[int, TerminationCondition] = {
    0: TC.optimal,  # Solve_Succeeded
    1: TC.feasible,  # Solved_To_Acceptable_Level (looser acceptable_* tolerances)
    2: TC.infeasible,  # Infeasible_Problem_Detected
    3: TC.minStepLength,  # Search_Direction_Becomes_Too_Small
    4: TC.unbounded,  # Diverging_Iterates
    5: TC.userInterrupt,  # User_Requested_Stop
    6: TC.feasible,  # Feasible_Point_Found
    -1: TC.maxIterations,  # Maximum_Iterations_Exceeded
    -2: TC.noSolution,  # Restoration_Failed (not a proof of infeasibility)
    -3: TC.solverFailure,  # Error_In_Step_Computation
    -4: TC.maxTimeLimit,  # Maximum_CpuTime_Exceeded
    -5: TC.maxTimeLimit,  # Maximum_WallTime_Exceeded
    -10: TC.invalidProblem,  # Not_Enough_Degrees_Of_Freedom
    -11: TC.invalidProblem,  # Invalid_Problem_Definition
    -12: TC.error,  # Invalid_Option
    -13: TC.internalSolverError,  # Invalid_Number_Detected
    -100: TC.internalSolverError,  # Unrecoverable_Exception
    -101: TC.error,  # NonIpopt_Exception_Thrown (an evaluation raised)
    -102: TC.resourceInterrupt,  # Insufficient_Memory
    -199: TC.internalSolverError,  # Internal_Error
}
"""Pyomo's termination condition for each Ipopt return code."""

_SOLUTION_STATUS = {
    TC.optimal: SolutionStatus.optimal,
    TC.feasible: SolutionStatus.feasible,
    TC.infeasible: SolutionStatus.infeasible,
    TC.unbounded: SolutionStatus.unbounded,
    TC.maxIterations: SolutionStatus.stoppedByLimit,
    TC.maxTimeLimit: SolutionStatus.stoppedByLimit,
}

CAPABILITIES = frozenset({"linear", "quadratic_objective", "quadratic_constraint",
                          "nonlinear"})
"""What the solver takes (Pyomo's capability names); no integer, SOS1 or SOS2."""

QUIET = {"print_level": 0, "sb": "yes", "check_derivatives_for_naninf": "yes"}
"""The options under the user's: Ipopt's own defaults otherwise (``tol`` 1e-8, monotone
barrier, ``max_iter`` 3000), as with Pyomo's ``ipopt`` solver, not avoidopt's tuned set;
but a NaN or an infinity in a derivative is Ipopt's "invalid number" status, never handed
to MUMPS (a segmentation fault)."""

NOTHING_TO_DO = frozenset({"warmstart", "keepfiles", "report_timing", "logfile", "solnfile",
                           "suffixes", "solver_io", "io_options"})
"""``solve`` keywords of Pyomo's solvers that mean nothing here: the variables' values are
always the initial point, no file is written, declared IMPORT suffixes are always filled."""

FEASIBILITY_TOL = 1e-6
"""Constraint violation accepted when every variable is fixed (nothing for Ipopt to do)."""


class AvoidoptSolver:
    """Pyomo solver plugin: Ipopt through cyipopt on avoidopt's compiled NLP.

    Attributes:
        options: Ipopt options for every solve (``opt.options["max_iter"] = 100``); Ipopt's
            own defaults otherwise (see :data:`QUIET`).
        last: The :class:`~avoidopt.nlp.ipopt.IpoptResult` of the last solve.
    """

    name = "avoidopt"

    def __init__(self, **kwds: Any) -> None:
        io = kwds.pop("solver_io", None)
        if io not in (None, "python", "direct"):
            raise ValueError(f"solver 'avoidopt' compiles models in Python; solver_io={io!r} "
                             "is not one of None, 'python'")
        self.options: dict[str, Any] = dict(kwds.pop("options", None) or {})
        self._model: Any = None
        self._nlp: Any = None
        self._signature: Any = None
        self.last: Any = None

    # ---- Pyomo's solver protocol ----
    def available(self, exception_flag: bool = True) -> bool:
        """Whether cyipopt loads (it is a dependency: always, unless the install is broken)."""
        try:
            from avoidopt.nlp.library import load_cyipopt  # first use: cyipopt loads here

            load_cyipopt()
        except Exception as exc:
            if exception_flag:
                raise RuntimeError(f"solver 'avoidopt' is not available: {exc}") from exc
            return False
        return True

    def license_is_valid(self) -> bool:
        """No licence needed."""
        return True

    def version(self) -> tuple[int, ...]:
        """The version of the Ipopt that solves (``(3, 14, 19)``)."""
        from avoidopt.nlp.library import build  # first use: cyipopt loads here

        return tuple(int(p) for p in build().ipopt.split(".") if p.isdigit())

    def has_capability(self, capability: str) -> bool:
        """Whether the solver takes models with ``capability`` (Pyomo's names)."""
        return capability in CAPABILITIES

    def warm_start_capable(self) -> bool:
        """Yes: the variables' current values are always the initial point."""
        return True

    def problem_format(self) -> None:
        """No file format: models are compiled in memory."""
        return None

    def results_format(self) -> None:
        """No file format: results are built in memory."""
        return None

    def default_variable_value(self) -> None:
        """Variables Ipopt did not solve for keep their values."""
        return None

    def __enter__(self) -> AvoidoptSolver:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    # ---- persistent use ----
    def set_instance(self, model: Any) -> None:
        """Compile ``model`` now; later ``solve()`` calls without a model re-solve it."""
        self._compiled(model)

    def _compiled(self, model: Any) -> Any:
        """The compiled NLP of ``model``: the kept one unless its structure changed."""
        from avoidopt.errors import CompileError
        from avoidopt.nlp import compile_model  # first use: CasADi loads here
        from avoidopt.nlp.signature import changes, signature

        now = signature(model)
        if model is not self._model or changes(self._signature, now):
            self._nlp = compile_model(model, feasibility=True)
            self._model, self._signature = model, now
        else:  # a domain changed since the compile would be relaxed silently
            discrete = [v for v in self._nlp.variables if not v.is_continuous()]
            if discrete:
                raise CompileError(f"{discrete[0].name} is a {discrete[0].domain} variable: "
                                   "Ipopt solves continuous models only")
        return self._nlp

    # ---- solve ----
    def solve(self, model: Any = None, *, tee: bool = False, load_solutions: bool = True,
              options: dict[str, Any] | None = None, timelimit: float | None = None,
              symbolic_solver_labels: bool = False, **other: Any) -> SolverResults:
        """Solve ``model`` (or the instance set with :meth:`set_instance`).

        Args:
            model: A Pyomo model or block with at most one active objective.
            tee: Show Ipopt's iteration log.
            load_solutions: Load the primal values and suffixes into the model.
            options: Ipopt options for this solve (on top of :attr:`options`).
            timelimit: Wall-clock limit in seconds (Ipopt's ``max_wall_time``).
            symbolic_solver_labels: Label the results by component name.
            **other: Pyomo's other ``solve`` keywords (:data:`NOTHING_TO_DO`): accepted,
                nothing to do here.

        Raises:
            ValueError: No model, or a keyword Pyomo's solvers do not take (a typo).
            avoidopt.errors.CompileError: A component that has no smooth form (integer
                variables, SOS, logical constraints, undiscretised derivatives) or an
                unsupported expression, named.
            avoidopt.errors.InputError: An option Ipopt rejects.
            ValueError: A mutable parameter or fixed variable that is not a finite number
                (NaN in a bound would drop the constraint).
        """
        from avoidopt.nlp import solve_nlp  # first use: cyipopt loads here

        unknown = sorted(set(other) - NOTHING_TO_DO)
        if unknown:
            raise ValueError(f"solver 'avoidopt' passed unrecognized keywords: "
                             f"{', '.join(unknown)}")
        model = self._model if model is None else model
        if model is None:
            raise ValueError("solve() needs a model, or set_instance(model) first")
        t0 = time.perf_counter()
        nlp = self._compiled(model)
        _refuse_nonfinite(nlp)
        merged = {**self.options, **(options or {})}
        if tee:
            merged.setdefault("print_level", 5)
        if timelimit is not None:
            merged["max_wall_time"] = float(timelimit)
        with _shown(tee):
            result = _fixed_point(nlp) if nlp.n == 0 else solve_nlp(
                nlp, options=merged, option_source="SolverFactory('avoidopt') options",
                defaults=QUIET)
        self.last = result
        results = _results(model, nlp, result)
        tc = results.solver.termination_condition
        if tc in _SOLUTION_STATUS:  # Ipopt has a point worth loading
            kernel = _is_kernel(model)
            if load_solutions and results.solver.status == SolverStatus.warning:
                _LOG.warning("Loading a solution with termination condition %s into model "
                             "%s: %s", tc, model.name, result.message)
            if load_solutions and not kernel:
                _load(model, nlp, result)
            else:
                soln, smap = _solution(nlp, result, tc, symbolic_solver_labels)
                if kernel:  # pyomo.kernel reads the map from the solution itself
                    soln.symbol_map, soln.default_variable_value = smap, None
                if load_solutions:
                    model.load_solution(soln)
                else:
                    results.solution.insert(soln)
                    results._smap = smap
        results.solver.wallclock_time = time.perf_counter() - t0
        return results


def _refuse_nonfinite(nlp: Any) -> None:
    """Every parameter and fixed variable the NLP reads must be a finite number.

    Ipopt takes a NaN bound for none: ``x >= p`` with ``p`` NaN would be dropped and the
    answer called optimal.
    """
    def finite(v: Any) -> bool:
        try:
            return math.isfinite(float(v))
        except (TypeError, ValueError):
            return False

    values = [getattr(p, "value", None) for p in nlp.params]
    bad = [(p.name, v) for p, v in zip(nlp.params, values, strict=True) if not finite(v)]
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise ValueError(f"{bad[0][0]} is {bad[0][1]}{more}: mutable parameters and fixed "
                         "variables must be finite numbers")
    import numpy as np

    # the bounds as evaluated (a constant NaN, sqrt(-1), 1/1e-320): NaN is no bound to
    # Ipopt, and a lower bound of +inf (an upper of -inf) one no point meets
    lbg, ubg = nlp.constraint_bounds(np.asarray(values, float))
    lbx, ubx = nlp.variable_bounds()
    for items, lo, up in ((nlp.constraints, lbg, ubg), (nlp.variables, lbx, ubx)):
        wrong = np.isnan(lo) | np.isnan(up) | (lo == np.inf) | (up == -np.inf)
        if wrong.any():
            k = int(np.flatnonzero(wrong)[0])
            raise ValueError(f"{items[k].name} has bounds [{lo[k]}, {up[k]}]: a bound must "
                             "be a number (NaN bounds nothing), not +inf below or -inf above")


def _is_kernel(model: Any) -> bool:
    """Whether ``model`` is a ``pyomo.kernel`` block (it loads solutions its own way)."""
    from pyomo.core.kernel.block import IBlock

    return isinstance(model, IBlock)


def _shown(tee: bool) -> Any:
    """Ipopt's log (written by C to file descriptor 1) into ``sys.stdout`` when ``tee``.

    So that it shows in a notebook, as with Pyomo's own solvers.
    """
    if not tee:
        return contextlib.nullcontext()
    from pyomo.common.tee import capture_output

    return capture_output(sys.stdout, capture_fd=True)


def _fixed_point(nlp: Any) -> Any:
    """The outcome when every variable is fixed: optimal if the constraints hold.

    Infeasible otherwise, and Ipopt's ``Invalid_Number_Detected`` (an error) when the
    objective or a constraint is not a finite number there (``log(-1)`` was "optimal",
    objective NaN). Ipopt is not called: it has nothing to move.
    """
    import numpy as np

    from avoidopt.nlp.ipopt import IpoptResult
    from avoidopt.nlp.status import from_ipopt

    p = nlp.param_values()
    x = np.zeros(0)
    g = np.asarray(nlp.fn_g(x, p)).ravel()
    lbg, ubg = nlp.constraint_bounds(p)
    ok = bool(np.all(g >= lbg - FEASIBILITY_TOL) and np.all(g <= ubg + FEASIBILITY_TOL))
    code = 0 if ok else 2
    f = float(np.asarray(nlp.fn_f(x, p)).ravel()[0]) * nlp.sense
    zeros = np.zeros(nlp.m)
    bad = [c.name for c, v in zip(nlp.constraints, g, strict=True) if not np.isfinite(v)]
    if not np.isfinite(f) or bad:
        what = (f"the objective is {f}" if not np.isfinite(f) else
                f"constraint {bad[0]} is not a number" + (f" (and {len(bad) - 1} more)"
                                                          if len(bad) > 1 else ""))
        return IpoptResult(from_ipopt(-13), -13, f"every variable is fixed, and {what} there",
                           0, f, x, zeros, x, x, 0.0, 0.0)
    return IpoptResult(from_ipopt(code), code, "every variable is fixed; the constraints "
                       + ("hold" if ok else "are violated"), 0, f, x, zeros, x, x, 0.0, 0.0)


def _results(model: Any, nlp: Any, result: Any) -> SolverResults:
    """Pyomo's ``SolverResults`` of an Ipopt outcome: problem and solver sections."""
    from avoidopt.nlp.library import build

    tc = IPOPT_TERMINATION.get(result.ipopt_status, TC.error)
    results = SolverResults()
    results.problem.name = model.name
    results.problem.sense = "minimize" if nlp.sense > 0 else "maximize"
    results.problem.number_of_objectives = 1 if nlp.objective is not None else 0
    results.problem.number_of_constraints = nlp.m
    results.problem.number_of_variables = nlp.n
    results.problem.number_of_continuous_variables = nlp.n
    results.problem.number_of_binary_variables = 0
    results.problem.number_of_integer_variables = 0
    if tc in (TC.optimal, TC.feasible) and nlp.objective is not None:
        # a feasible point's objective bounds the optimum from one side
        side = "upper_bound" if nlp.sense > 0 else "lower_bound"
        setattr(results.problem, side, result.objective)
    results.solver.name = f"avoidopt {__version__} (Ipopt {build().ipopt}, cyipopt)"
    results.solver.termination_condition = tc
    results.solver.status = TC.to_solver_status(tc)
    results.solver.return_code = result.ipopt_status
    results.solver.message = result.message
    results.solver.termination_message = result.message
    results.solver.iterations = result.iterations
    return results


def _suffix_values(nlp: Any, result: Any) -> dict[str, tuple[list[Any], Any]]:
    """Suffix name -> (components, values), in Pyomo's sign conventions.

    ``dual`` is the derivative of the optimal objective with respect to the constraint's
    bound (minimise and maximise alike: Ipopt minimises ``sense * f``, its multipliers are
    of ``L = sense * f + mult_g^T g``); ``ipopt_zL_out >= 0`` and ``ipopt_zU_out <= 0`` for a
    minimisation, both negated for a maximisation, as Ipopt's AMPL interface reports them;
    ``rc`` is their sum, the reduced cost.
    """
    sense = nlp.sense
    z_l, z_u = sense * result.mult_x_L, -sense * result.mult_x_U
    return {"dual": (nlp.constraints, -sense * result.mult_g),
            "rc": (nlp.variables, z_l + z_u),
            "ipopt_zL_out": (nlp.variables, z_l), "ipopt_zU_out": (nlp.variables, z_u)}


def _load(model: Any, nlp: Any, result: Any) -> None:
    """Load primal values and the suffixes the model declares.

    As Pyomo's ``model.solutions.load_from`` would (stale flags included), without the
    symbol map and results containers, which cost more than Ipopt on large models.
    """
    from pyomo.core.base.suffix import active_import_suffix_generator
    from pyomo.core.staleflag import StaleFlagManager

    StaleFlagManager.mark_all_as_stale()
    for v, value in zip(nlp.variables, result.x.tolist(), strict=True):
        v.set_value(value, skip_validation=True)
    declared = dict(active_import_suffix_generator(model))
    for suffix in declared.values():
        suffix.clear_all_values()
    for name, (components, values) in _suffix_values(nlp, result).items():
        if name in declared:
            suffix = declared[name]
            for c, value in zip(components, values.tolist(), strict=True):
                suffix[c] = value
    StaleFlagManager.mark_all_as_stale(delayed=True)


def _solution(nlp: Any, result: Any, tc: Any, symbolic: bool) -> tuple[Solution, Any]:
    """The solution entry of a results object and its symbol map (``load_solutions=False``)."""
    import numpy as np
    from pyomo.core.base.label import NumericLabeler, TextLabeler
    from pyomo.core.base.symbol_map import SymbolMap

    labeler = TextLabeler() if symbolic else NumericLabeler("x")
    smap = SymbolMap()
    soln = Solution()
    soln.status = _SOLUTION_STATUS[tc]
    values = _suffix_values(nlp, result)
    rc, z_l, z_u = (values[k][1].tolist() for k in ("rc", "ipopt_zL_out", "ipopt_zU_out"))
    for v, x, r, zl, zu in zip(nlp.variables, result.x.tolist(), rc, z_l, z_u, strict=True):
        soln.variable[smap.getSymbol(v, labeler)] = {
            "Value": x, "Rc": r, "ipopt_zL_out": zl, "ipopt_zU_out": zu}
    for con, d in zip(nlp.constraints, values["dual"][1].tolist(), strict=True):
        soln.constraint[smap.getSymbol(con, labeler)] = {"Dual": d}
    if nlp.objective is not None:
        soln.objective[smap.getSymbol(nlp.objective, labeler)] = {
            "Value": float(result.objective)}
    if not np.isfinite(result.objective):
        soln.status = SolutionStatus.unknown
    return soln, smap


def register() -> None:
    """Register ``avoidopt`` with Pyomo's ``SolverFactory`` (once)."""
    if "avoidopt" not in SolverFactory:
        SolverFactory.register("avoidopt", doc="Ipopt through cyipopt on models compiled "
                               "to CasADi derivatives by avoidopt (no ASL)")(AvoidoptSolver)
