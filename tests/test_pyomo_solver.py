"""``pyo.SolverFactory('avoidopt')`` on Pyomo's own solver test models and on models written here.

Pyomo's test models (``pyomo.solvers.tests.models``, shipped with Pyomo) are solved the way
Pyomo's own writer tests solve them (``pyomo/solvers/tests/checks/test_writers.py``): through
``SolverFactory``, results loaded with ``model.solutions.load_from``, then Pyomo's
``validate_current_solution`` compares variables, constraints, objectives, stale flags and
the ``dual`` and ``rc`` suffixes with the expected values. Pyomo's wheel does not ship
those expected values; ``tests/data/pyomo_models/*.json`` are the files beside the models in
the Pyomo repository (github.com/Pyomo/pyomo, commit 2744a2446cc5, BSD licence), unchanged.
"""

from __future__ import annotations

import math
import unittest
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest
from pyomo.core.kernel.block import IBlock
from pyomo.opt import SolverStatus, TerminationCondition

import avoidopt  # noqa: F401 (registers the solver)
from avoidopt.errors import CompileError, InputError

pytest.importorskip("pyomo.solvers.tests.models")
import pyomo.solvers.tests.models  # noqa: E402,F401 (registers Pyomo's test models)
import pyomo.solvers.tests.models.LP_unique_duals  # noqa: E402,F401 (registered, not imported)
from pyomo.solvers.tests.models.base import all_models  # noqa: E402

DATA = Path(__file__).parent / "data" / "pyomo_models"
TC = TerminationCondition
CONTINUOUS = {"linear", "quadratic_objective", "quadratic_constraint"}
MODELS = sorted(name for name, cls in all_models().items() if cls.capabilities <= CONTINUOUS)


def test_every_continuous_pyomo_test_model_is_covered():
    # the suite this file runs (pyomo.environ models and their pyomo.kernel twins): a
    # Pyomo upgrade that adds a model shows up here
    assert len(MODELS) >= 40
    assert {"LP_simple", "LP_duals_maximize", "LP_unbounded", "LP_infeasible1",
            "QCP_simple", "QP_simple", "LP_unused_vars", "LP_trivial_constraints"} <= set(MODELS)


@pytest.mark.parametrize("symbolic", [True, False], ids=["symbolic", "numeric"])
@pytest.mark.parametrize("name", MODELS)
def test_pyomo_test_model(name, symbolic):
    case = all_models(name)()
    if case.results_file is not None:
        case.results_file = str(DATA / Path(case.results_file).name)
    case.generate_model(["dual", "rc"])
    case.warmstart_model()
    opt, results = case.solve("avoidopt", "python", {}, {}, symbolic, False)
    tester = unittest.TestCase()
    case.post_solve_test_validation(tester, results)  # the model's expected termination
    tc = results.solver.termination_condition
    if tc in (TC.infeasible, TC.unbounded):
        assert case.solve_should_fail
        return
    assert tc == TC.optimal and results.solver.status == SolverStatus.ok
    if isinstance(case.model, IBlock):  # as Pyomo's writer tests load each kind
        case.model.load_solution(results.Solution)
    else:
        case.model.solutions.load_from(results,
                                       default_variable_value=opt.default_variable_value())
    ok, message = case.validate_current_solution(suffixes=case.test_suffixes,
                                                 exclude_suffixes={})
    assert ok, message


def test_pyomo_test_model_loaded_by_solve():
    # the default load_solutions=True path: values and suffixes straight into the model
    case = all_models("LP_duals_maximize")()
    case.results_file = str(DATA / "LP_duals_maximize.json")
    case.generate_model(["dual", "rc"])
    results = pyo.SolverFactory("avoidopt").solve(case.model)
    assert results.solver.termination_condition == TC.optimal
    assert len(results.solution) == 0  # loaded, as Pyomo's solvers leave it
    ok, message = case.validate_current_solution(suffixes=case.test_suffixes,
                                                 exclude_suffixes={})
    assert ok, message


def _box() -> pyo.ConcreteModel:
    """max 3x + 2y s.t. x + y <= 4, x <= 3 (bound), y >= 0: x = 3, y = 1, dual 2."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, 3))
    m.y = pyo.Var(bounds=(0, None))
    m.cap = pyo.Param(initialize=4.0, mutable=True)
    m.c = pyo.Constraint(expr=m.x + m.y <= m.cap)
    m.obj = pyo.Objective(expr=3 * m.x + 2 * m.y, sense=pyo.maximize)
    for s in ("dual", "rc", "ipopt_zL_out", "ipopt_zU_out"):
        setattr(m, s, pyo.Suffix(direction=pyo.Suffix.IMPORT))
    return m


def test_maximise_duals_and_bound_multipliers_follow_pyomo():
    m = _box()
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert (m.x.value, m.y.value) == pytest.approx((3, 1), abs=1e-6)
    assert pyo.value(m.obj) == pytest.approx(11, abs=1e-6)
    assert res.problem.lower_bound == pytest.approx(11, abs=1e-6)
    # d(obj*)/d(cap) = 2; the upper bound on x is worth 3 - 2 = 1 per unit
    assert m.dual[m.c] == pytest.approx(2, abs=1e-5)
    assert m.rc[m.x] == pytest.approx(1, abs=1e-5)
    assert m.rc[m.x] == pytest.approx(m.ipopt_zL_out[m.x] + m.ipopt_zU_out[m.x], abs=1e-9)
    assert m.ipopt_zL_out[m.y] == pytest.approx(0, abs=1e-5)


def test_persistent_resolve_reuses_the_compiled_model():
    m = _box()
    opt = pyo.SolverFactory("avoidopt")
    opt.set_instance(m)
    nlp = opt._nlp
    for cap, x, y in ((4.0, 3, 1), (10.0, 3, 7), (2.0, 2, 0)):
        m.cap = cap
        res = opt.solve()
        assert res.solver.termination_condition == TC.optimal
        assert (m.x.value, m.y.value) == pytest.approx((x, y), abs=1e-5)
        assert opt._nlp is nlp  # a parameter change recompiles nothing
    m.x.setub(1.0)  # bounds are read at every solve
    opt.solve()
    assert m.x.value == pytest.approx(1, abs=1e-6) and opt._nlp is nlp
    m.extra = pyo.Constraint(expr=m.y <= 0.5)  # a structural change is compiled in
    opt.solve()
    assert opt._nlp is not nlp
    assert m.y.value == pytest.approx(0.5, abs=1e-6)
    m.extra.deactivate()
    opt.solve()
    assert m.y.value == pytest.approx(1.0, abs=1e-6)
    m.y.domain = pyo.Integers  # no structural change, but no longer an NLP
    with pytest.raises(CompileError, match="y is a Integers variable"):
        opt.solve()


def test_fixed_variables_are_parameters_and_keep_their_values():
    m = _box()
    m.x.fix(1.0)
    pyo.SolverFactory("avoidopt").solve(m)
    assert m.x.value == 1.0 and m.y.value == pytest.approx(3, abs=1e-6)
    m.y.fix(2.0)  # nothing left to solve for: the constraints are checked
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert pyo.value(m.obj) == pytest.approx(7)
    m.y.fix(5.0)
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.infeasible


def test_a_model_without_objective_is_a_feasibility_problem():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=3.0)
    m.c = pyo.Constraint(expr=m.x ** 2 == 2)
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    # to Ipopt's tol 1e-6 on the residual, from the positive side it started on
    assert m.x.value ** 2 == pytest.approx(2, abs=1e-6) and m.x.value > 0


def test_limits_map_to_pyomo_terminations():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(range(50), initialize=-1.2)
    m.obj = pyo.Objective(expr=sum(100 * (m.x[i + 1] - m.x[i] ** 2) ** 2 + (1 - m.x[i]) ** 2
                                   for i in range(49)))
    opt = pyo.SolverFactory("avoidopt")
    res = opt.solve(m, options={"max_iter": 2})
    assert res.solver.termination_condition == TC.maxIterations
    res = opt.solve(m, timelimit=1e-9)
    assert res.solver.termination_condition == TC.maxTimeLimit
    res = opt.solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert np.allclose([m.x[i].value for i in range(50)], 1.0, atol=1e-5)


def test_tee_shows_ipopt_log_through_sys_stdout(capsys):
    pyo.SolverFactory("avoidopt").solve(_box(), tee=True)
    out = capsys.readouterr().out
    assert "EXIT: Optimal Solution Found." in out and "iter    objective" in out
    pyo.SolverFactory("avoidopt").solve(_box())
    assert capsys.readouterr().out == ""


def test_a_mistyped_keyword_is_refused():
    with pytest.raises(ValueError, match="unrecognized keywords: tea"):
        pyo.SolverFactory("avoidopt").solve(_box(), tea=True)
    pyo.SolverFactory("avoidopt").solve(_box(), warmstart=True, keepfiles=False)


def test_a_bad_option_is_refused_by_name():
    with pytest.raises(InputError, match="no_such_option"):
        pyo.SolverFactory("avoidopt").solve(_box(), options={"no_such_option": 1})


@pytest.mark.parametrize("build, named", [
    (lambda m: setattr(m, "n", pyo.Var(domain=pyo.Integers)), "n is a Integers variable"),
    (lambda m: (setattr(m, "v", pyo.Var([1, 2], bounds=(0, 1))),
                setattr(m, "sos", pyo.SOSConstraint(var=m.v, sos=1))), "sos is an SOS"),
    (lambda m: setattr(m, "lc", pyo.LogicalConstraint(expr=pyo.BooleanVar().equivalent_to(
        True))), "lc is a logical constraint"),
])
def test_what_has_no_smooth_form_is_refused_naming_it(build, named):
    m = _box()
    build(m)
    if hasattr(m, "n"):
        m.c2 = pyo.Constraint(expr=m.x + m.n <= 3)
    with pytest.raises(CompileError, match=named):
        pyo.SolverFactory("avoidopt").solve(m)


def test_expr_if_with_comparisons_solves():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(-2, 2), initialize=1.5)
    # a smooth-enough piecewise cost: (x - 1)^2 right of 0, x^2 + 1 (its value there) left
    m.obj = pyo.Objective(expr=pyo.Expr_if(IF=m.x >= 0, THEN=(m.x - 1) ** 2, ELSE=m.x ** 2 + 1))
    m.r = pyo.Constraint(expr=pyo.Expr_if(IF=pyo.inequality(-1, m.x, 1.2), THEN=m.x, ELSE=0)
                         <= 0.8)
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert m.x.value == pytest.approx(0.8, abs=1e-6)


def test_an_unsupported_expression_names_its_constraint():
    m = _box()
    m.e2 = pyo.Constraint(expr=pyo.ExternalFunction(library="nothing.so", function="f")(m.x)
                          <= 1)
    with pytest.raises(CompileError, match="^e2: "):
        pyo.SolverFactory("avoidopt").solve(m)


def test_kernel_blocks_load_and_resolve():
    import pyomo.kernel as pmo

    b = pmo.block()
    b.x = pmo.variable(lb=0)
    b.p = pmo.parameter(2.0)
    b.e = pmo.expression((b.x - b.p) ** 2)
    b.o = pmo.objective(b.e)
    b.c = pmo.constraint(b.x <= 1)
    b.dual = pmo.suffix(direction=pmo.suffix.IMPORT)
    opt = pyo.SolverFactory("avoidopt")
    assert opt.solve(b).solver.termination_condition == TC.optimal
    # min (x - 2)^2, x <= 1: x = 1, d(obj*)/d(ub) = 2 (x - 2) = -2
    assert b.x.value == pytest.approx(1, abs=1e-6) and b.dual[b.c] == pytest.approx(-2, abs=1e-5)
    nlp = opt._nlp
    b.p.value = 0.5
    opt.solve(b)
    assert b.x.value == pytest.approx(0.5, abs=1e-6) and opt._nlp is nlp
    b.c.ub = 0.3  # a kernel constraint's bound is part of its structure
    opt.solve(b)
    assert b.x.value == pytest.approx(0.3, abs=1e-6) and opt._nlp is not nlp


def test_other_formats_are_refused():
    # Pyomo's factory logs a constructor's error and returns an unavailable stand-in
    assert not pyo.SolverFactory("avoidopt", solver_io="nl").available(exception_flag=False)
    assert pyo.SolverFactory("avoidopt").available()
    assert pyo.SolverFactory("avoidopt").version() >= (3, 14)


# ---- pyomo.dae: optimal control discretised by Pyomo's collocation transformation ----


def _lq(ncp: int, nfe: int) -> pyo.ConcreteModel:
    """min int_0^1 x^2 + u^2 dt, x' = u, x(0) = 1."""
    from pyomo.dae import ContinuousSet, DerivativeVar

    m = pyo.ConcreteModel()
    m.t = ContinuousSet(bounds=(0, 1))
    m.x = pyo.Var(m.t)
    m.u = pyo.Var(m.t)
    m.dx = DerivativeVar(m.x, wrt=m.t)
    m.ode = pyo.Constraint(m.t, rule=lambda m, t: m.dx[t] == m.u[t])
    m.x[0].fix(1.0)
    m.q = pyo.Var(m.t)  # running cost integral as a state: q' = x^2 + u^2, q(0) = 0
    m.dq = DerivativeVar(m.q, wrt=m.t)
    m.cost = pyo.Constraint(m.t, rule=lambda m, t: m.dq[t] == m.x[t] ** 2 + m.u[t] ** 2)
    m.q[0].fix(0.0)
    m.obj = pyo.Objective(expr=m.q[1])
    return m


def test_dae_linear_quadratic_regulator_matches_the_riccati_solution():
    # Riccati: p' = p^2 - 1, p(1) = 0 gives p(t) = tanh(1 - t), so J* = p(0) x0^2 = tanh(1)
    # and u*(t) = -p(t) x(t)
    m = _lq(ncp=3, nfe=20)
    with pytest.raises(CompileError, match="not discretised"):
        pyo.SolverFactory("avoidopt").solve(m)
    pyo.TransformationFactory("dae.collocation").apply_to(m, nfe=20, ncp=3, scheme="LAGRANGE-RADAU")
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert pyo.value(m.obj) == pytest.approx(math.tanh(1.0), abs=1e-7)
    t = 0.5
    assert m.u[t].value == pytest.approx(-math.tanh(1 - t) * m.x[t].value, abs=1e-4)


def test_dae_finite_differences_converge_to_the_riccati_solution():
    # backward Euler is first order: the error in J* shrinks with the step
    errors = []
    for nfe in (50, 200):
        m = _lq(ncp=1, nfe=nfe)
        pyo.TransformationFactory("dae.finite_difference").apply_to(m, nfe=nfe, scheme="BACKWARD")
        res = pyo.SolverFactory("avoidopt").solve(m)
        assert res.solver.termination_condition == TC.optimal
        errors.append(abs(pyo.value(m.obj) - math.tanh(1.0)))
    assert errors[1] < errors[0] / 3 and errors[1] < 2e-3


def test_dae_minimum_energy_double_integrator_matches_the_closed_form():
    # min 1/2 int_0^1 u^2 dt, x'' = u, x(0) = 0, v(0) = 1, x(1) = v(1) = 0: the optimal
    # u = -4 + 6t (Bryson and Ho's rendezvous), so J* = 2; cubic states, so collocation
    # with three Radau points is exact up to the solver tolerance
    from pyomo.dae import ContinuousSet, DerivativeVar

    m = pyo.ConcreteModel()
    m.t = ContinuousSet(bounds=(0, 1))
    m.x, m.v, m.u, m.q = (pyo.Var(m.t) for _ in range(4))
    m.dx, m.dv, m.dq = (DerivativeVar(w, wrt=m.t) for w in (m.x, m.v, m.q))
    m.e1 = pyo.Constraint(m.t, rule=lambda m, t: m.dx[t] == m.v[t])
    m.e2 = pyo.Constraint(m.t, rule=lambda m, t: m.dv[t] == m.u[t])
    m.e3 = pyo.Constraint(m.t, rule=lambda m, t: m.dq[t] == 0.5 * m.u[t] ** 2)
    m.x[0].fix(0)
    m.v[0].fix(1)
    m.q[0].fix(0)
    m.end = pyo.ConstraintList()
    m.end.add(m.x[1] == 0)
    m.end.add(m.v[1] == 0)
    m.obj = pyo.Objective(expr=m.q[1])
    pyo.TransformationFactory("dae.collocation").apply_to(m, nfe=4, ncp=3, scheme="LAGRANGE-RADAU")
    res = pyo.SolverFactory("avoidopt").solve(m)
    assert res.solver.termination_condition == TC.optimal
    assert pyo.value(m.obj) == pytest.approx(2.0, abs=1e-6)
    for t in (0.25, 0.5, 1.0):
        assert m.u[t].value == pytest.approx(-4 + 6 * t, abs=1e-4)


def test_all_fixed_with_a_nan_objective_or_row_is_an_error_not_optimal():
    """log(-1) at the only point there is was 'optimal', objective NaN (issue 35, row 11)."""
    import pyomo.environ as pyo

    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=-1.0)
    m.x.fix()
    m.o = pyo.Objective(expr=pyo.log(m.x))
    r = pyo.SolverFactory("avoidopt").solve(m)
    assert r.solver.termination_condition != pyo.TerminationCondition.optimal
    assert "objective is nan" in str(r.solver.message)
    m.x.fix(2.0)
    m.c = pyo.Constraint(expr=pyo.sqrt(m.x - 5) >= 0)
    r = pyo.SolverFactory("avoidopt").solve(m)
    assert "constraint c is not a number" in str(r.solver.message)
    m.x.fix(9.0)
    assert pyo.SolverFactory("avoidopt").solve(m).solver.termination_condition == \
        pyo.TerminationCondition.optimal


NAN_AT_START = """
import pyomo.environ as pyo
import avoidopt
m = pyo.ConcreteModel()
m.x = pyo.Var()
m.y = pyo.Var()
m.o = pyo.Objective(expr=m.x + m.y)
m.x.set_value(0.0)
m.c = pyo.Constraint(expr=m.y / m.x == 1)
r = pyo.SolverFactory("avoidopt").solve(m)
print(r.solver.termination_condition, "|", r.solver.message)
"""


@pytest.mark.parametrize("frontend", ["cyipopt", "c"])
def test_a_non_finite_value_at_the_start_is_a_status_naming_it_not_a_crash(frontend):
    """y / x == 1 at x = 0 was a segmentation fault, exit 139, both front ends (row 2)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "AVOIDOPT_FRONTEND": frontend}
    res = subprocess.run([sys.executable, "-c", NAN_AT_START], capture_output=True, text=True,
                         env=env, timeout=120)
    assert res.returncode == 0, res.stderr[-500:]
    assert "invalid number" in res.stdout and "At the start point constraint c is nan" in \
        res.stdout


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_parameter_is_an_error_not_a_dropped_constraint(bad):
    """Issue 46, item 6: ``x >= p`` with ``p`` NaN was dropped and the answer optimal."""
    m = pyo.ConcreteModel()
    m.p = pyo.Param(initialize=2.0, mutable=True)
    m.x = pyo.Var(initialize=5.0)
    m.c = pyo.Constraint(expr=m.x >= m.p)
    m.o = pyo.Objective(expr=m.x**2)
    opt = pyo.SolverFactory("avoidopt")
    assert opt.solve(m).solver.termination_condition == TerminationCondition.optimal
    assert pyo.value(m.x) == pytest.approx(2.0, abs=1e-6)
    m.p = bad  # a re-solve of the same instance
    with pytest.raises(ValueError, match=r"p is (nan|inf|-inf): mutable parameters"):
        opt.solve(m)
    fresh = m.clone()  # and a first solve
    with pytest.raises(ValueError, match="must be finite numbers"):
        pyo.SolverFactory("avoidopt").solve(fresh)


@pytest.mark.parametrize("how", ["constant nan", "immutable nan", "sqrt of -1", "1/tiny",
                                 "2 * 1e308"])
def test_a_bound_that_evaluates_to_nan_or_the_wrong_infinity_is_an_error(how):
    """Found by an attack on the fix above: not only a mutable parameter can make a bound
    NaN (dropped) or +inf below (no point meets it); each was reported optimal."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=5.0)
    m.o = pyo.Objective(expr=m.x**2)
    nan = float("nan")
    if how == "constant nan":
        m.c = pyo.Constraint(expr=m.x >= nan)
    elif how == "immutable nan":
        m.p = pyo.Param(initialize=nan)
        m.c = pyo.Constraint(expr=m.x >= m.p)
    else:
        value = {"sqrt of -1": -1.0, "1/tiny": 1e-320, "2 * 1e308": 1e308}[how]
        m.p = pyo.Param(initialize=value, mutable=True)
        bound = {"sqrt of -1": pyo.sqrt(m.p), "1/tiny": 1.0 / m.p, "2 * 1e308": 2.0 * m.p}[how]
        m.c = pyo.Constraint(expr=m.x >= bound)
    with pytest.raises(ValueError, match=r"c has bounds .*: a bound must be a number"):
        pyo.SolverFactory("avoidopt").solve(m)
