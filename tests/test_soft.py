"""No safe plan: starting inside a PV is detected, and the soft problem gives the least-bad
manoeuvre, recorded as infeasible with its penetration."""

import pytest

import avoidopt
from avoidopt.records import build_record
from avoidopt.scenario import load_scenario, scenario_with


@pytest.fixture(scope="module")
def dome():
    return load_scenario("hemisphere")


def test_start_inside_a_pv_is_detected_and_reported(dome):
    sc = scenario_with(dome, {"initial_state": {"xc_m": 1450.0, "yc_m": 150.0}})
    problem = avoidopt.compile(sc)
    sol = problem.solve()
    assert sol.inside == ("dome",)
    assert sol.status == "infeasible" and "inside dome" in sol.message
    # two axes: the soft solve converged, and there is no safe plan
    assert sol.termination == "optimal" and not sol.safety.safe and not sol.is_feasible
    assert "inside dome" in sol.safety.reason and sol.safety.penetration_m["dome"] > 0.0
    rec = build_record(sol)
    assert rec["termination"] == "optimal" and rec["safety"]["verdict"] == "no_safe_plan"
    assert rec["inside_at_start"] == ["dome"]
    pv = rec["prohibited_volumes"][0]
    assert pv["min_gauge"] < 1.0 and pv["penetration_m_lower_bound"] > 0.0
    assert rec["soft"]["slack"]["dome"] > 1e-3
    assert not rec["certificate"]["passed"]


def test_inside_without_fallback_is_still_a_recorded_failure(dome):
    sc = scenario_with(dome, {"initial_state": {"xc_m": 1450.0, "yc_m": 150.0},
                              "solver": {"soft_fallback": False}})
    sol = avoidopt.compile(sc).solve()
    assert sol.inside == ("dome",) and sol.status != "optimal" and sol.slack is None


def test_unavoidable_tower_gives_the_least_bad_manoeuvre():
    sc = load_scenario("hemisphere")
    sc = scenario_with(sc, {
        "initial_state": {"xc_m": 1000.0, "zc_m": 100.0},
        "initial_input": {"mu_deg": 0.0},
        "prohibited_volumes": [{"name": "tower", "kind": "cylinder",
                                "center_xy_m": [1500.0, 0.0], "radius_m": 150.0}]})
    problem = avoidopt.compile(sc)
    sol = problem.solve()
    assert sol.inside == () and sol.status == "infeasible"
    assert "hard solve ended" in sol.message
    rec = build_record(sol)
    # flying straight crosses the tower's axis (gauge 0); the least-bad plan turns away
    pv = rec["prohibited_volumes"][0]
    assert 0.1 < pv["min_gauge"] < 1.0
    assert 0.0 < pv["penetration_m_lower_bound"] < 150.0 * 0.9


def test_least_penetration_from_a_shift_finds_the_hard_plan(dome):
    """Where a plan exists, the soft problem started from a shifted hard solution (its
    values carried over by variable name) converges to it: slacks within tolerance and
    the same trajectory as the hard solve from the same start (the penalty is exact)."""
    from avoidopt.guess import Shift
    from avoidopt.solution import SLACK_TOL

    problem = avoidopt.compile(dome)
    first = problem.solve()
    x1, u1 = first.x[3], first.u[3]
    soft = problem.solve_least_penetration(x1, u1, 1.2, Shift(first, 1.2))
    hard = problem.solve(x0=x1, u0=u1, t0_s=1.2, init=Shift(first, 1.2))
    assert soft.init == hard.init == "shift:3"
    assert soft.is_feasible and soft.status == "optimal"
    assert max(soft.slack.values()) <= SLACK_TOL
    assert abs(soft.x - hard.x).max(axis=0)[:3].max() < 1.0  # m
    # the same optimum, up to what slacks within their tolerance can buy: 1e-6 of gauge
    # on each of the hundreds of exclusion rows, at their multipliers
    assert soft.objective == pytest.approx(hard.objective, abs=1e-3)


def test_a_soft_twin_built_after_an_edit_from_python_holds_the_edited_pv():
    """Issue 46, item 2: the soft twin is built on first use; built after ``move_pv`` or
    ``set_pv``, it must hold the PVs as edited, not the scenario's. Before the fix, a start
    moved inside the dome came back optimal, safe and certified (the record listed the
    dome where it was)."""
    import numpy as np

    from avoidopt.shapes import NormBall
    from avoidopt.verify import certify

    problem = avoidopt.compile("hemisphere")
    problem.move_pv("dome", center_m=np.zeros(3))  # the start is now inside it
    assert problem._soft is None
    sol = problem.solve()
    dome = next(pv for pv in problem.scene.pvs if pv.name == "dome")
    assert float(dome.gauge(sol.x[:1, :3])[0]) < 1.0
    assert sol.status != "optimal" and not sol.safety.safe
    record = build_record(sol)
    listed = next(pv for pv in record["prohibited_volumes"] if pv["name"] == "dome")
    assert listed["center"] == [0.0, 0.0, 0.0]
    assert not certify(record)["passed"]
    # a ball set in the path before the twin exists: whatever the answer, it is the ball's
    problem = avoidopt.compile("hemisphere")
    ball = NormBall(np.array([3000.0, 0.0, 150.0]), np.full(3, 1500.0)).canonical("dome")
    problem.set_pv(ball)
    sol = problem.solve(options={"max_iter": 60})
    record = build_record(sol)
    listed = next(pv for pv in record["prohibited_volumes"] if pv["name"] == "dome")
    assert listed["center"] == [3000.0, 0.0, 150.0]
    clear = float(ball.distance_lower_bound_m(sol.x[:, :3]).min())
    assert not (sol.status == "optimal" and sol.safety.safe) or clear >= 23.0
    assert certify(record)["passed"] == (sol.status == "optimal" and sol.safety.safe)


def test_a_soft_twin_edited_apart_is_never_the_one_that_answers():
    """An attack: the twin edited on its own (``problem.soft_twin.move_pv``). The least-
    penetration solve answered with the twin's far dome; now the twin is built again
    from the scene whenever its PVs are not the scene's."""
    problem = avoidopt.compile("hemisphere")
    problem.soft_twin.move_pv("dome", center_m=[9000.0, 9000.0, 0.0])
    assert problem.soft_twin.scene_key == problem.scene_key
    sol = problem.solve_least_penetration(problem.x0, problem.u0, 0.0, "zero")
    listed = next(pv for pv in build_record(sol)["prohibited_volumes"] if pv["name"] == "dome")
    assert listed["center"] == [1500.0, 150.0, 0.0]
