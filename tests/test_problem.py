"""The compile-once problem object: initialisation from a previous result."""

import json

import numpy as np
import pytest

import avoidopt
from avoidopt.errors import ScenarioError
from avoidopt.records import build_record, write_result


def test_initialise_from_a_previous_result(tmp_path):
    problem = avoidopt.compile("hemisphere")
    first = problem.solve()
    write_result(build_record(first), tmp_path)
    again = problem.solve(init=str(tmp_path / "result.json"))
    assert again.status == "optimal"
    assert again.init.startswith("result:")
    assert again.objective == pytest.approx(first.objective, rel=1e-5)
    # (no longer fewer iterations than the reference start: with the default clearance the
    # primal optimum with zero duals took 20 against 17 when measured)


def test_initialise_from_a_bad_record(tmp_path):
    problem = avoidopt.compile("hemisphere")
    (tmp_path / "r.json").write_text(json.dumps({"trajectory": {}}))
    with pytest.raises(ScenarioError, match="not a result record"):
        problem.solve(init=str(tmp_path / "r.json"))


def test_primal_dual_warm_start_from_own_solution():
    problem = avoidopt.compile("hemisphere")
    first = problem.solve()
    again = problem.solve(init=first)
    assert again.init == "solution" and again.status == "optimal"
    assert again.iterations <= 3
    assert again.objective == pytest.approx(first.objective, rel=1e-6)


def test_solution_of_another_structure_falls_back_to_reference():
    other = avoidopt.compile("polyhedron").solve()
    problem = avoidopt.compile("hemisphere")
    sol = problem.solve(init=other)
    assert sol.init == "reference" and sol.status == "optimal"


def test_scenario_init_path_is_relative_to_the_scenario(tmp_path):
    from tests.conftest import ROOT

    problem = avoidopt.compile("hemisphere")
    write_result(build_record(problem.solve()), tmp_path / "prev")
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    (tmp_path / "again.yaml").write_text(text + "init: prev/result.json\n")
    sol = avoidopt.compile(tmp_path / "again.yaml").solve()
    assert sol.status == "optimal" and sol.init.endswith("prev/result.json")


def test_shifted_solution_is_feasible_for_the_next_problem():
    """Section III.B: with perfect tracking, the shifted plan (tail flown along the terminal
    ray under u_f, end duals from eta) satisfies every constraint of the problem 1.2 s on."""
    import numpy as np

    from avoidopt.guess import Shift

    problem = avoidopt.compile("hemisphere")
    first = problem.solve()
    problem.set_state(first.x[3], first.u[3])
    assert problem.initialise(Shift(first, 1.2)) == "shift:3"
    nlp = problem.nlp
    p = nlp.param_values()
    x = nlp.primal_values()
    g = np.asarray(nlp.fn_g(x, p)).ravel()
    lbg, ubg = nlp.constraint_bounds(p)
    lbx, ubx = nlp.variable_bounds()
    violation = max(np.max(lbg - g), np.max(g - ubg), np.max(lbx - x), np.max(x - ubx))
    assert violation < 1e-5
    sol = problem.solve(init=Shift(first, 1.2))
    assert sol.status == "optimal" and sol.init == "shift:3"


def test_shift_with_multipliers_reaches_the_same_optimum():
    from avoidopt.guess import Shift

    problem = avoidopt.compile("hemisphere")
    first = problem.solve()
    ref = problem.solve(x0=first.x[3], u0=first.u[3], init="reference")
    problem.set_state(problem.scene.x0, problem.scene.u0)
    first = problem.solve()
    dual = problem.solve(x0=first.x[3], u0=first.u[3], init=Shift(first, 1.2, duals=True))
    assert dual.status == "optimal" and dual.init == "shift-duals:3"
    # the same optimum: the same trajectory (to a millimetre), and the same cost to Ipopt's
    # stopping tolerance (tol 1e-6; the cost is about 0.04, so a relative bound would ask
    # for more than the solver promises)
    assert np.abs(np.asarray(dual.x)[:, :3] - np.asarray(ref.x)[:, :3]).max() < 1e-3
    assert dual.objective == pytest.approx(ref.objective, abs=1e-6)


def test_a_solution_is_a_dataframe_with_units_in_its_columns():
    import avoidopt

    sol = avoidopt.compile("hemisphere").solve()
    df = sol.to_dataframe()
    assert list(df.columns) == ["t_s", "xc_m", "yc_m", "zc_m", "gamma_rad", "chi_rad", "V_mps",
                                "alpha_rad", "mu_rad", "throttle"]
    assert len(df) == len(sol.t_s) and df["zc_m"].max() == sol.x[:, 2].max()
    deg = sol.to_dataframe(angles="deg")
    assert np.allclose(deg["chi_deg"], np.degrees(df["chi_rad"]))
    assert deg["gamma_deg"].iloc[0] == 0.0  # a level start: no 1e-17 noise


def test_a_solve_given_no_state_starts_from_the_scenarios_not_the_last_solves():
    """Issue 46, item 5: the README's sequence, ``solve(x0=...)`` then ``solve(init=...)``."""
    from avoidopt.guess import Turn

    problem = avoidopt.compile("hemisphere")
    sol = problem.solve()
    later = problem.solve(x0=sol.x[3], u0=sol.u[3], t0_s=1.2, init="zero")
    assert np.allclose(later.x[0], sol.x[3])
    turned = problem.solve(init=Turn(-1))
    assert np.allclose(turned.x[0], problem.scene.x0, atol=1e-9)  # the scenario's, t0 = 0
    assert np.array_equal(turned.u0, problem.scene.u0) and turned.t0_s == 0.0
    problem.set_state(x0=sol.x[5], u0=sol.u[5], t0_s=2.0)  # a standing state: kept
    assert np.allclose(problem.solve().x[0], sol.x[5], atol=1e-9)
    assert np.allclose(problem.solve(x0=sol.x[6]).x[0], sol.x[6], atol=1e-9)
    assert np.allclose(problem.solve().x[0], sol.x[5], atol=1e-9)


def test_the_standing_state_is_set_only_by_set_state():
    """An attack on the fix above: an adopted answer (a race's) and a partial set_state
    after a one-off solve made the one-off state the standing one."""
    problem = avoidopt.compile("hemisphere")
    xb = problem.scene.x0.copy()
    xb[1] -= 30.0
    one_off = problem.solve(x0=xb)
    assert problem.adopt(one_off.ipopt, one_off.init, problem.solve_key, xb, problem.u0,
                         0.0) is not None
    assert np.allclose(problem.solve().x[0], problem.scene.x0, atol=1e-9)
    problem.solve(x0=xb)
    problem.set_state(t0_s=0.5)  # the time only: the state is the standing one
    sol = problem.solve()
    assert np.allclose(sol.x[0], problem.scene.x0, atol=1e-9) and sol.t0_s == 0.5


def test_a_refused_set_pv_changes_nothing():
    """A shape change needs a rebuild, which a model the user extended refuses: the scene,
    its fingerprint and the record keep the PV as it was (before, the scene held the new
    PV and the model the old one, and the next plan flew through the new one, certified)."""
    import pyomo.environ as pyo

    from avoidopt.errors import ModelChangedError
    from avoidopt.shapes import Box

    problem = avoidopt.compile("hemisphere")
    problem.model.end_alt = pyo.Constraint(expr=problem.model.x[50, "zc"] >= 100)
    first = problem.solve()
    key, dome = problem.scene_key, problem.scene.pvs[0]
    box = Box(first.x[25, :3], np.array([80.0, 80.0, 80.0])).canonical("dome")
    with pytest.raises(ModelChangedError):
        problem.set_pv(box)
    assert problem.scene.pvs[0] is dome and problem.scene_key == key and not problem.edited
    rec = build_record(problem.solve())
    assert rec["prohibited_volumes"][0]["kind"] == "hemisphere"


def test_an_episode_record_lists_the_pvs_it_was_flown_against(tmp_path):
    from avoidopt.records.episode import build_episode_record

    path = tmp_path / "short.yaml"
    path.write_text((__import__("tests.conftest", fromlist=["ROOT"]).ROOT / "scenarios"
                     / "hemisphere.yaml").read_text() + "simulation:\n  duration_s: 4.0\n")
    problem = avoidopt.compile(path)
    episode = avoidopt.simulate(problem)
    problem.move_pv("dome", center_m=[9000.0, 9000.0, 0.0])  # after the episode
    rec = build_episode_record(episode)
    assert rec["prohibited_volumes"][0]["center"] == [1500.0, 150.0, 0.0]


def test_set_pv_with_another_norm_order_solves_the_new_ball(tmp_path):
    """Issue 50: a p = 3 ball replaced by a p = 4 ball kept the old dual exponent (1.5) in
    its rows, with no rebuild: the model solved another PV than the scene and the record
    held. Every number a row bakes in is the PV's structure (``pv_structure``)."""
    from avoidopt.shapes import NormBall
    from tests.conftest import ROOT

    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    ball = ("  - name: dome\n    kind: ball\n    center_m: [1500.0, 150.0, 0.0]\n"
            "    radius_m: 250.0\n    p: {p}\n")
    start = text.index("  - name: dome")
    scenes = {}
    for p in (3, 4):
        scenes[p] = tmp_path / f"p{p}.yaml"
        scenes[p].write_text(text[:start] + ball.format(p=p))
    problem = avoidopt.compile(scenes[3])
    three = problem.solve()
    four = NormBall(np.array([1500.0, 150.0, 0.0]), np.full(3, 250.0), 4.0).canonical("dome")
    problem.set_pv(four)
    edited = problem.solve()
    fresh = avoidopt.compile(scenes[4]).solve()
    assert three.status == edited.status == fresh.status == "optimal"
    assert abs(three.objective - fresh.objective) > 1e-3 * abs(fresh.objective)
    assert edited.iterations == fresh.iterations
    assert abs(edited.objective - fresh.objective) <= 1e-9 * abs(fresh.objective)


def test_set_pv_with_another_capsule_proportion_solves_the_new_capsule(tmp_path):
    """The capsule's proportion (half-length over radius) is baked into its polar row: a
    longer wire set from Python is a new structure, rebuilt, and solves as a fresh load."""
    from avoidopt.shapes import Capsule

    head = ("initial_state: {xc_m: 0, zc_m: 150, V_mps: 130}\nhorizon: {N: 30, tf_s: 20}\n"
            "prohibited_volumes:\n  - {name: wire, kind: capsule, start_m: [1500, %s, 400], "
            "end_m: [1500, %s, 0], radius_m: 30}\n")
    short, long = tmp_path / "short.yaml", tmp_path / "long.yaml"
    short.write_text(head % (400, -400))
    long.write_text(head % (800, -800))
    from avoidopt.ocp.data import pv_structure

    problem = avoidopt.compile(short)
    before = problem.solve()
    old = problem.scene.pvs[0]
    new = Capsule(np.array([1500.0, 800.0, 400.0]), np.array([1500.0, -800.0, 0.0]),
                  30.0).canonical("wire")
    assert pv_structure(new) != pv_structure(old)  # the proportion is in it
    problem.set_pv(new)
    edited = problem.solve()
    fresh = avoidopt.compile(long).solve()
    assert before.status == edited.status == fresh.status == "optimal"
    assert edited.iterations == fresh.iterations
    assert abs(edited.objective - fresh.objective) <= 1e-9 * abs(fresh.objective)
    assert abs(before.objective - fresh.objective) > 1e-3 * abs(fresh.objective)
