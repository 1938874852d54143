"""The second guess: the shifted plan or the first fallback, solved in a helper process."""

import json
import shutil

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import avoidopt
from avoidopt.cli import app
from avoidopt.control.second import STOP_HELPER, STOP_LOOP, SecondGuess, cores, racing
from avoidopt.errors import ScenarioError
from avoidopt.guess import Reference
from avoidopt.scenario import load_scenario, scenario_with
from tests.conftest import ROOT

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


def _short(**changes):
    """The trap with a short horizon (its solves take tens of milliseconds)."""
    return scenario_with(load_scenario("four-cylinders-trap"),
                         {"horizon": {"N": 10, "tf_s": 20.0}, **changes})


@pytest.fixture(scope="module")
def problem():
    p = avoidopt.compile(_short())
    p.wait_for_library()
    return p


@pytest.fixture(scope="module")
def helper(problem):
    h = SecondGuess()
    h.load(problem.scenario, f"{problem.scenario_hash}/{problem.scene_key}")
    yield h
    h.close()
    assert h.proc.poll() is not None  # it ended when its input closed


@pytest.mark.parametrize("frontend", ["cyipopt", pytest.param("c", marks=needs_gcc)])
def test_a_raised_stop_flag_ends_the_solve_at_its_next_iteration(frontend):
    p = avoidopt.compile(_short(solver={"frontend": frontend, "codegen": frontend == "c"}))
    p.wait_for_library()
    full = p.solve(init="zero", soft_fallback=False)
    p.stop = np.ones(1, dtype=np.intc)
    stopped = p.solve(init="zero", soft_fallback=False)
    assert stopped.ipopt.frontend == frontend
    assert full.status == "optimal" and full.iterations > 3
    assert stopped.status == "stopped" and stopped.iterations == 0
    assert not stopped.is_feasible
    p.stop[0] = 0  # lowered: the same solve as without a flag
    again = p.solve(init="zero", soft_fallback=False)
    assert (again.status, again.iterations) == ("optimal", full.iterations)


def test_the_helpers_answer_loads_as_the_same_solve_here(problem, helper):
    x, u = problem.x0.copy(), problem.u0.copy()
    helper.start(x, u, 0.0, Reference(), False, {})
    answer = helper.answer()
    assert answer.error == "" and answer.wall_s > 0 and answer.cpu_s > 0
    here = problem.solve(x0=x, u0=u, t0_s=0.0, init=Reference(), soft_fallback=False)
    there = problem.adopt(answer.result, answer.label, answer.key, x, u, 0.0)
    assert there is not None and there.init == here.init == "reference"
    assert (there.status, there.iterations) == (here.status, here.iterations)
    assert here.status == "optimal" and here.is_feasible and there.is_feasible
    np.testing.assert_allclose(there.x, here.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(there.u, here.u, rtol=0, atol=1e-12)
    assert there.nlp_key == here.nlp_key
    # the answer of another NLP is never loaded
    assert problem.adopt(answer.result, answer.label, "not-this-nlp", x, u, 0.0) is None


def test_a_plan_in_the_helper_stops_the_loops_solve(problem, helper):
    x, u = problem.x0.copy(), problem.u0.copy()
    helper.start(x, u, 0.0, Reference(), True, {})  # the soft problem from the reference
    answer = helper.answer()
    assert answer.result.status == "optimal"
    assert helper.flags[STOP_LOOP] == 1 and helper.flags[STOP_HELPER] == 0
    problem.stop = helper.flags[STOP_LOOP:STOP_LOOP + 1]
    try:
        mine = problem.solve(x0=x, u0=u, t0_s=0.0, init="zero", soft_fallback=False)
    finally:
        problem.stop = None
    assert (mine.status, mine.iterations) == ("stopped", 0)
    soft = problem.soft_twin.adopt(answer.result, answer.label, answer.key, x, u, 0.0)
    assert soft is not None and soft.is_feasible and soft.slack


def test_the_loop_stops_the_helper(problem, helper):
    x, u = problem.x0.copy(), problem.u0.copy()
    helper.start(x, u, 0.0, Reference(), False, {"max_iter": 100_000})
    helper.stop()
    answer = helper.answer()
    assert (answer.result.status, answer.result.iterations) == ("stopped", 0)
    assert helper.flags[STOP_LOOP] == 0
    helper.start(x, u, 0.0, Reference(), False, {})  # the next start lowers the flags
    assert helper.answer().result.status == "optimal"


def test_a_helper_that_cannot_solve_answers_with_the_error(helper):
    helper.start(np.zeros(2), np.zeros(3), 0.0, Reference(), False, {})  # a state of 2
    answer = helper.answer()
    assert answer.result is None and answer.error


def _scenario_file(tmp_path, **simulation):
    data = yaml.safe_load((ROOT / "scenarios" / "four-cylinders-trap.yaml").read_text())
    data["horizon"] = {**data.get("horizon", {}), "N": 10, "tf_s": 20.0}
    data.setdefault("simulation", {}).update(simulation)
    path = tmp_path / "trap.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("second_init", ["shift", "fallback"])
def test_an_episode_with_a_second_guess_records_both_starts(tmp_path, second_init):
    scenario = _scenario_file(tmp_path, init="zero", second_guess="process",
                              second_guess_init=second_init, duration_s=6.0)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["simulate", str(scenario), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    ep = json.loads((out / "episode.json").read_text())
    assert ep["simulation"]["second_guess"] == "process"
    assert len(ep["cycles"]) == 5
    for n, c in enumerate(ep["cycles"]):
        # zero here against, in the helper, the soft reference where there is no plan
        # to shift (the first cycle) or second_guess_init says so; else the shifted plan
        assert " beside " in c["init"] and "zero" in c["init"]
        if n == 0 or second_init == "fallback":
            assert "soft reference" in c["init"] and "shift" not in c["init"]
        else:
            assert "shift" in c["init"] and "soft" not in c["init"]
        assert c["status"] == "optimal"
        assert c["wall_s"] >= c["solve_s"] > 0


def test_a_second_guess_needs_wall_deadlines(tmp_path):
    scenario = _scenario_file(tmp_path, second_guess="process", deadline="iterations")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(scenario)
    msgs = [str(p) for p in exc.value.problems]
    assert any("simulation" in m and "second_guess: process needs deadline: wall" in m
               for m in msgs)


@pytest.mark.parametrize(("setting", "deadline", "have", "at_once", "race"), [
    ("auto", "wall", 2, 1, True),  # a core for the loop, one for its helper
    ("auto", "wall", 4, 2, True),
    ("auto", "wall", 2, 2, False),  # two workers on two cores: no core for a helper
    ("auto", "wall", 3, 2, False),
    ("auto", "wall", 1, 1, False),
    ("auto", "iterations", 8, 1, False),  # which answers first is a matter of wall time
    ("auto", "none", 8, 1, False),
    ("process", "wall", 1, 4, True),  # asked for: raced whatever the machine
    ("none", "wall", 8, 1, False),
])
def test_auto_races_where_each_episode_has_a_spare_core(setting, deadline, have, at_once,
                                                        race):
    settings = _short(simulation={"second_guess": setting, "deadline": deadline}).simulation
    raced, why = racing(settings, at_once, have)
    assert raced is race
    assert why.startswith(setting)
    if setting == "auto" and deadline == "wall":
        assert f"{have} core(s) for {at_once} episode(s)" in why


def test_an_episode_records_whether_a_helper_raced(tmp_path):
    """The default (auto): a helper here on two cores; none when the campaign fills them."""
    from avoidopt.control import simulate
    from avoidopt.records.episode import build_episode_record

    p = avoidopt.compile(_short(simulation={"init": "zero", "duration_s": 2.4}))
    assert p.scenario.simulation.second_guess == "auto"
    crowded = build_episode_record(simulate(p, episodes_at_once=cores()))
    assert crowded["second_guess"]["used"] == "none"
    assert "auto: only" in crowded["second_guess"]["why"]
    assert all(" beside " not in c["init"] for c in crowded["cycles"])
    if cores() < 2:
        return
    alone = build_episode_record(simulate(p))
    assert alone["second_guess"] == {"setting": "auto", "used": "process",
                                     "why": f"auto: {cores()} core(s) for 1 episode(s) at once"}
    assert all(" beside " in c["init"] for c in alone["cycles"])


def test_an_extended_model_gets_no_second_guess(problem):
    import pyomo.environ as pyo

    from avoidopt.control.loop import Simulator

    p = avoidopt.compile(_short(simulation={"second_guess": "process", "init": "zero"}))
    p.model.floor = pyo.Constraint(expr=p.model.x[p.data.N, "zc"] >= 0.0)
    sim = Simulator(p)
    assert sim.second is None  # its copy in the helper would lack the floor
    assert sim.second_guess == "none" and "extensions" in sim.second_guess_why
    q = avoidopt.compile(_short(simulation={"second_guess": "process", "init": "zero"}))
    assert Simulator(q).second is not None


def test_a_start_up_solve_runs_beside_the_cycles_and_its_plan_is_shifted(problem, helper):
    """``simulation.startup: helper``. With no plan to shift, a cycle begins the hard
    problem's solve in the helper, without a deadline, and goes on without racing it; the
    plan that comes back is what the next cycle shifts. Until the cycles have a plan of
    their own a start-up is begun again from the plan in hand; then no more."""
    import time

    from avoidopt.aircraft.simulate import fly
    from avoidopt.control.budget import Budget
    from avoidopt.control.solves import CycleSolver

    settings = problem.scenario.simulation.model_copy(update={"startup": "helper",
                                                              "init": "shift"})
    solver = CycleSolver(problem, settings)
    solver.second = helper
    x, u = problem.x0.copy(), problem.u0.copy()
    first = solver.solve(x, u, 1.2, budget=Budget("iterations", np.inf, 2))  # late
    assert solver.startups == [{"t0_s": 1.2, "init": "reference"}]
    assert helper.background and " beside " not in first.init and not first.is_feasible
    assert solver.latest is None
    waited = time.monotonic()
    while not helper.arrived():
        assert time.monotonic() - waited < 120.0, "the start-up solve never came back"
        time.sleep(0.01)
    x2 = fly(problem.scene.aircraft, x, u, 1.2)[1][-1]
    second = solver.solve(x2, u, 2.4)
    back, again = solver.startups
    assert back["t0_s"] == 1.2 and back["back_s"] == 2.4 and back["status"] == "optimal"
    assert back["outcome"] == "answered" and back["iterations"] > 0
    assert again == {"t0_s": 2.4, "init": "shift"}  # the cycles had no plan of their own
    assert second.init.startswith("shift:") and second.is_feasible
    assert solver.latest is second
    x3 = fly(problem.scene.aircraft, x2, u, 1.2)[1][-1]
    solver.solve(x3, u, 3.6)
    assert len(solver.startups) == 2  # the cycles' own plan: no start-up begun
    assert solver.latest.t0_s == 3.6  # the cycle's own plan, not the start-up's
    # the start-up still running was told to stop (not waited for: no cycle waits on
    # the helper); its answer is read at the next cycle, which races a guess in it again
    waited = time.monotonic()
    while helper.background and not helper.arrived():
        assert time.monotonic() - waited < 120.0, "the start-up never stopped"
        time.sleep(0.01)
    x4 = fly(problem.scene.aircraft, x3, u, 1.2)[1][-1]
    fourth = solver.solve(x4, u, 4.8, budget=Budget("wall", 30.0, 0))
    assert not helper.background and " beside " in fourth.init
    assert solver.startups[1]["outcome"] in ("answered",  # it came back first, or:
                                             "stopped: the cycles have a plan of their own")
    assert back["used"] and "used" not in solver.startups[1]
    assert len(solver.startups) == 2


def test_a_start_up_still_running_ends_with_its_episode(problem, helper):
    """A start-up left running would keep the helper busy into the next episode (no race
    there, or a log that is not its own): the episode's end stops it and says so."""
    from avoidopt.control.budget import Budget
    from avoidopt.control.solves import CycleSolver

    settings = problem.scenario.simulation.model_copy(update={"startup": "helper",
                                                              "init": "shift"})
    solver = CycleSolver(problem, settings)
    solver.second = helper
    solver.solve(problem.x0.copy(), problem.u0.copy(), 1.2,
                 budget=Budget("iterations", np.inf, 2))
    assert helper.background and solver.startups[0] == {"t0_s": 1.2, "init": "reference"}
    solver.end_start_up()
    assert not helper.background and not helper.pending
    assert solver.startups[0]["outcome"] in ("stopped at the episode's end",)
    helper.start(problem.x0.copy(), problem.u0.copy(), 0.0, Reference(), False, {})
    answer = helper.answer().result  # free for the next solve: this one's answer, run
    assert answer.status != "stopped" and answer.iterations > 0
