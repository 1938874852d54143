"""A Pyomo user's changes to problem.model are compiled into the next solve or refused."""

import numpy as np
import pyomo.environ as pyo
import pytest

import avoidopt
from avoidopt.errors import ModelChangedError
from avoidopt.scenario import load_scenario, scenario_with


@pytest.fixture()
def problem():
    return avoidopt.compile("hemisphere")


def test_an_added_constraint_is_honoured_and_a_deactivated_one_dropped(problem):
    free = problem.solve()
    assert free.is_optimal and free.x[-1, 2] < 290.0  # ends lower without the floor
    m = problem.model
    m.end_alt = pyo.Constraint(expr=m.x[50, "zc"] >= 300)
    floor = problem.solve()
    assert floor.is_optimal and floor.x[-1, 2] >= 300.0 - 1e-4
    assert problem.watch.extensions == ("added constraint end_alt",)
    assert pyo.value(m.x[50, "zc"]) >= 300.0 - 1e-4  # loaded back into the model too
    m.end_alt.deactivate()
    again = problem.solve()
    assert again.x[-1, 2] == pytest.approx(free.x[-1, 2], abs=1e-3)


def test_a_changed_objective_and_a_fixed_variable_are_honoured(problem):
    m = problem.model
    base = problem.solve()
    m.cost.expr = m.cost.expr + 50.0 * (m.x[50, "yc"] / 1e3 - 0.5) ** 2
    pulled = problem.solve()
    assert abs(pulled.x[-1, 1] - 500.0) < abs(base.x[-1, 1] - 500.0)
    m.u[5, "mu"].fix(0.0)
    fixed = problem.solve()
    assert fixed.u[5, 1] == 0.0 and "fixed u[5,mu]" in problem.watch.extensions
    m.u[5, "mu"].unfix()
    problem.solve()
    assert "freed u[5,mu]" in problem.watch.extensions


def test_changed_envelope_bounds_are_refused_with_the_variable_named(problem):
    problem.model.x[10, "zc"].setlb(200.0)
    with pytest.raises(ModelChangedError, match=r"bounds of x\[10,zc\].*add a constraint"):
        problem.solve()


def test_a_rebuild_of_an_extended_model_is_refused():
    sc = scenario_with(load_scenario("hemisphere"), {"prohibited_volumes": [
        {"name": "dome", "kind": "hemisphere", "center_m": [1500.0, 150.0, 0.0],
         "radius_m": 250.0},
        {"name": "far", "kind": "box", "center_m": [12000.0, 0.0, 300.0],
         "size_m": [200.0, 200.0, 600.0]}]})
    problem = avoidopt.compile(sc)
    assert [pv.name for pv in problem.data.pvs] == ["dome"]  # "far" is culled
    problem.model.end_alt = pyo.Constraint(expr=problem.model.x[50, "zc"] >= 300)
    assert problem.solve().x[-1, 2] >= 300.0 - 1e-4
    near = problem.x0.copy()
    near[0] = 10000.0  # now "far" is within reach: the model must be rebuilt
    with pytest.raises(ModelChangedError, match="extended .*added constraint end_alt.*culling"):
        problem.solve(x0=near)


def test_an_extended_problem_has_no_soft_fallback(problem):
    problem.model.end_alt = pyo.Constraint(expr=problem.model.x[50, "zc"] >= 300)
    inside = problem.x0.copy()
    inside[:3] = [1450.0, 150.0, 150.0]  # inside the dome: no safe plan
    sol = problem.solve(x0=inside)
    assert not sol.is_feasible and sol.slack is None  # the hard outcome, no soft problem
    assert np.all(np.isfinite(sol.x))


def test_exclusive_checks_the_model_on_entry_and_once_more_after_it(problem):
    m = problem.model
    m.end_alt = pyo.Constraint(expr=m.x[50, "zc"] >= 300)  # before: compiled on entry
    with problem.exclusive():
        assert problem.watch.extensions == ("added constraint end_alt",)
        floor = problem.solve()
        assert floor.x[-1, 2] >= 300.0 - 1e-4
        m.end_alt.deactivate()  # inside: not looked for before this solve
        inside = problem.solve()
        assert inside.x[-1, 2] >= 300.0 - 1e-4
        assert problem.watch.extensions == ("added constraint end_alt",)
    after = problem.solve()  # the first solve after it compiles the change
    assert "removed or deactivated constraint end_alt" in problem.watch.extensions
    assert after.x[-1, 2] < 290.0


def test_the_multipliers_reach_the_suffixes_at_once_or_when_exclusive_ends(problem):
    """A single solve fills ``model.dual`` at once; inside exclusive() (an episode) the
    suffixes wait, empty, until it ends, then hold the last solve's multipliers."""
    m = problem.model
    sol = problem.solve()
    assert [m.dual[c] for c in problem.nlp.constraints] == sol.ipopt.mult_g.tolist()
    with problem.exclusive():
        first = problem.solve(init="zero")
        assert len(m.dual) == len(m.ipopt_zL_out) == 0  # none of another solve's either
        last = problem.solve(x0=first.x[3], u0=first.u[3])
        assert pyo.value(m.x[50, "zc"]) == last.x[50, 2]  # the values, though, at once
    assert [m.dual[c] for c in problem.nlp.constraints] == last.ipopt.mult_g.tolist()
    assert [m.ipopt_zL_out[v] for v in problem.nlp.variables] == last.ipopt.mult_x_L.tolist()
    assert [m.ipopt_zU_out[v] for v in problem.nlp.variables] == (
        -last.ipopt.mult_x_U).tolist()


def test_an_episode_checks_the_model_once():
    problem = avoidopt.compile("four-cylinders-trap")
    calls = []
    original = problem.watch.sync
    problem.watch.sync = lambda *a: calls.append(1) or original(*a)
    settings = problem.scenario.simulation.model_copy(
        update={"duration_s": 6.0, "deadline": "iterations"})
    episode = avoidopt.simulate(problem, settings)
    assert len(episode.cycles) >= 3
    assert len(calls) == 2  # the simulator's set-up, and on entering the episode


# ---- PV parameters: the verdict is against the PVs Ipopt saw (issue 34, item 8) ----

PV_PARAMETERS = [("pv_center", ("dome", "x"), 1200.0), ("pv_velocity", ("dome", "y"), 5.0),
                 ("pv_G", ("dome", 0, "x"), 1 / 100.0), ("pv_H", ("dome", 0, 0, "x"), 1 / 100.0),
                 ("pv_lipschitz", ("dome",), 1 / 100.0), ("pv_norm_floor", ("dome",), 1.0)]


@pytest.mark.parametrize("name, idx, value", PV_PARAMETERS, ids=[p[0] for p in PV_PARAMETERS])
def test_a_pv_parameter_written_on_the_model_is_refused(problem, name, idx, value):
    getattr(problem.model, name)[idx] = value
    with pytest.raises(ModelChangedError, match=rf"{name}\[.*move_pv"):
        problem.solve()


def test_ocp_set_pv_on_the_model_is_refused_too(problem):
    from dataclasses import replace

    from avoidopt import ocp

    dome = problem.data.pvs[0]
    ocp.set_pv(problem.model, replace(dome, center=np.array([1200.0, -400.0, 0.0])))
    with pytest.raises(ModelChangedError, match="pv_center"):
        problem.solve()


def test_move_pv_moves_it_for_ipopt_the_verdict_and_the_record(problem):
    from avoidopt.records import build_record

    before = problem.solve()
    problem.move_pv("dome", center_m=[1200.0, -400.0, 0.0])
    sol = problem.solve()
    assert sol.status == "optimal" and sol.safety.safe and not sol.safety.penetration_m
    dome = sol.context.pvs[0]
    assert np.allclose(dome.center, [1200.0, -400.0, 0.0])
    assert float(np.min(dome.gauge(sol.x[:, :3]))) >= 1.0  # against the moved dome
    assert not np.allclose(sol.x, before.x, atol=1.0)  # a new plan, not the old one
    rec = build_record(sol)
    assert rec["prohibited_volumes"][0]["center"] == [1200.0, -400.0, 0.0]
    assert rec["certificate"]["passed"]
    # the soft twin and a new shape follow
    problem.soft_twin  # noqa: B018 -- built now, then reshaped with the hard problem
    from avoidopt.shapes import Box

    problem.set_pv(Box(np.array([1500.0, 150.0, 60.0]), np.array([40.0, 40.0, 120.0]),
                       ).canonical("dome"))
    assert problem.soft_twin.data.pvs[0].kind == "box" == problem.data.pvs[0].kind
    assert problem.solve().status == "optimal"
    with pytest.raises(KeyError, match="nosuch"):
        problem.move_pv("nosuch", center_m=[0, 0, 0])
