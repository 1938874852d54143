"""Extreme initial states: the envelope widens to contain x(t0), u(t0) and shrinks back."""

import numpy as np
import pytest

import avoidopt
from avoidopt.ocp import resolve
from avoidopt.ocp.envelope import SHRINK_SHARE, envelope
from avoidopt.records import build_record
from avoidopt.scenario import load_scenario, scenario_with


@pytest.fixture(scope="module")
def hostile_start():
    """The issue's example: 35 deg bank in a 25 deg dive, 900 m up, engines at idle."""
    return scenario_with(load_scenario("hemisphere"), {
        "initial_state": {"zc_m": 900.0, "gamma_deg": -25.0, "V_mps": 150.0},
        "initial_input": {"mu_deg": 35.0, "alpha_deg": 4.0, "throttle": 0.0},
        "prohibited_volumes": [{"name": "dome", "kind": "hemisphere",
                                "center_m": [1800.0, 200.0, 0.0], "radius_m": 400.0}]})


def test_nominal_start_keeps_the_nominal_bounds():
    data = resolve(load_scenario("hemisphere"))
    env = envelope(data, data.x0, data.u0)
    assert env.widened == ()
    assert np.array_equal(env.x_ub[:-1], np.tile(data.x_ub, (data.N, 1)))
    assert np.array_equal(env.u_lb[0], data.u_lb)


def test_envelope_contains_the_start_and_shrinks_at_an_achievable_rate(hostile_start):
    data = resolve(hostile_start)
    env = envelope(data, data.x0, data.u0)
    assert set(env.widened) == {"gamma", "mu"}
    g = data.x0[3]
    assert env.x_lb[0, 3] == pytest.approx(g) and env.x_lb[-1, 3] == data.xN_lb[3]
    assert np.all(np.diff(env.x_lb[:, 3]) >= 0)  # shrinks, never widens again
    # bank bound: reachable from u(t0) at the rate limit, and back to 20 deg in time
    step = data.u_rate[1] * data.dt_s
    mu_ub = env.u_ub[:, 1]
    assert data.u0[1] - mu_ub[0] <= step + 1e-12
    assert np.all(-np.diff(mu_ub) <= SHRINK_SHARE * step + 1e-12)
    assert mu_ub[-1] == pytest.approx(data.u_ub[1])


def test_hostile_start_solves_instead_of_being_infeasible(hostile_start):
    problem = avoidopt.compile(hostile_start)
    sol = problem.solve()
    assert sol.status == "optimal"
    assert sol.x[0, 3] == pytest.approx(np.radians(-25.0))
    assert sol.x[-1, 3] >= -1e-6  # back in the terminal envelope: level or climbing
    rec = build_record(sol)
    assert rec["limits"]["widened"] == ["gamma", "mu"]
    assert rec["certificate"]["limits"]["passed"] and rec["certificate"]["passed"]
