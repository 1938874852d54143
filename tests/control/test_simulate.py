"""The receding-horizon loop end to end: episodes checked from episode.json alone."""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from avoidopt.cli import app
from tests.conftest import ROOT, independent_gauge

runner = CliRunner()


def _scenario_file(tmp_path, name, **simulation):
    """The shipped scenario with ``simulation`` changes; deadlines count iterations, not
    wall time, so that an episode is the same on a slow or busy machine."""
    data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    data.setdefault("simulation", {}).update({"deadline": "iterations", **simulation})
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _simulate(tmp_path, scenario, *args):
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(scenario), "-o", str(out), "--json", *args])
    assert res.exit_code in (0, 1), res.output
    return res, json.loads((out / "episode.json").read_text())


def _check_flown_outside(ep, tol=1e-6):
    """Every flown sample outside every PV, and the samples a continuous flight."""
    f = ep["flown"]
    t = np.asarray(f["t"])
    p = np.column_stack([f["xc"], f["yc"], f["zc"]])
    assert np.all(np.diff(t) > 0)
    assert np.diff(t).max() <= ep["simulation"]["sample_s"] + 1e-9
    # no jumps: consecutive samples no further apart than the speed allows
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert np.all(step <= np.asarray(f["V"][1:]) * np.diff(t) * 1.05 + 1e-6)
    for pv in ep["prohibited_volumes"]:
        g = independent_gauge(pv, p, t)
        assert g.min() >= 1 - tol, f"flown path inside {pv['name']} at t = {t[g.argmin()]:.2f} s"
        assert ep["min_gauge_per_pv"][pv["name"]]["min_gauge"] == pytest.approx(g.min())
    return t, p


def test_trap_with_shift_flies_outside_every_pv(tmp_path):
    from avoidopt.verify import check_episode

    scenario = _scenario_file(tmp_path, "four-cylinders-trap", duration_s=24.0)
    res, ep = _simulate(tmp_path, scenario, "--init", "shift")
    assert res.exit_code == 0
    t, p = _check_flown_outside(ep)
    assert check_episode(ep)["passed"] and check_episode(ep, scenario=str(scenario))["passed"]
    assert t[-1] == pytest.approx(24.0)
    # the pilot flies straight at the cylinder "ahead": the override must have fired
    assert ep["trigger_time_s"] is not None
    assert ep["triggers"][0]["threat_pv"] == "ahead"
    assert {c["init"] for c in ep["cycles"][1:]} >= {"shift:3"}
    modes = ep["flown"]["mode"]
    assert "override" in modes and modes[0] == "pilot"
    # the straight line it was on would have entered "ahead" (independent of the loop)
    ahead = next(pv for pv in ep["prohibited_volumes"] if pv["name"] == "ahead")
    line = p[0] + np.outer(np.linspace(0, 3000, 3001), [1.0, 0.0, 0.0])
    assert independent_gauge(ahead, line).min() < 1.0
    for key in ("t", "status", "iterations", "solve_s", "init"):
        assert all(key in c for c in ep["cycles"])


def test_hostile_pilot_triggers_and_misses_the_tower(tmp_path):
    scenario = _scenario_file(tmp_path, "hostile-pilot", duration_s=32.0)
    res, ep = _simulate(tmp_path, scenario)
    assert res.exit_code == 0
    _check_flown_outside(ep)
    trig = ep["triggers"][0]
    assert trig["threat_pv"] == "tower" and trig["plan_status"] == "optimal"
    # a last-chance trigger: the pilot flew on while every probe confirmed a plan one cycle
    # on, and the override came at the first cycle whose probe could not (failed or ran
    # out of budget), before the tower was entered
    probed = [c for c in ep["cycles"] if c["probe"] and c["t"] + 1e-9 < trig["t_s"]]
    fired = probed[-1]
    assert fired["action"] == "trigger" and fired["plan_t0_s"] == pytest.approx(trig["t_s"])
    assert fired["probe"]["late"] or fired["probe"]["status"] not in ("optimal", "acceptable")
    assert all(c["probe"]["status"] == "optimal" and not c["probe"]["late"]
               for c in probed[:-1])
    assert len(probed) >= 3 and trig["time_to_entry_s"] > 0
    # by then the pilot had closed in on the tower, well past half the way
    f = ep["flown"]
    tower = next(pv for pv in ep["prohibited_volumes"] if pv["name"] == "tower")
    p = np.column_stack([f["xc"], f["yc"], f["zc"]])
    d0 = np.linalg.norm(p[0] - tower["center"])
    k = int(np.searchsorted(f["t"], trig["t_s"]))
    assert np.linalg.norm(p[k] - tower["center"]) < 0.3 * d0
    assert f["mode"][k - 1] == "pilot" and f["mode"][k + 1] == "override"


def test_simulate_rejects_an_unknown_init(tmp_path):
    res = runner.invoke(app, ["simulate", "hemisphere", "--init", "sideways"])
    assert res.exit_code == 2
    assert "--init" in res.output and "Traceback" not in res.output


def test_feedback_tracking_in_wind_stays_within_a_margin():
    """Crosswind and a thrust shortfall the planner does not know: the inner loop keeps
    the aircraft within tens of metres of the plan, and a 40 m margin covers that."""
    import avoidopt
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario, scenario_with

    sc = scenario_with(load_scenario("hemisphere"), {
        "safety": {"margin_m": 40.0},
        "simulation": {"duration_s": 22.0,
                       "trigger": {"mode": "time_to_entry", "time_to_entry_s": 9.0},
                       "tracking": {"mode": "feedback", "wind_mps": [0.0, -10.0, 0.0],
                                    "thrust_factor": 0.9}}})
    ep = build_episode_record(avoidopt.simulate(avoidopt.compile(sc)))
    assert ep["trigger_time_s"] is not None
    err = np.array(ep["flown"]["tracking_error_m"], dtype=float)  # NaN while the pilot flies
    err = err[np.isfinite(err)]
    # the wind alone would carry it 200 m off the plan in 20 s
    assert 1.0 < err.max() < 40.0
    _check_flown_outside(ep)
    # and the verifier agrees: the samples follow its own dynamics in that wind, and the
    # wingtips stay out (half the span; the 40 m margin is the planner's allowance)
    from avoidopt.verify import check_episode

    cert = check_episode(ep)
    assert cert["passed"] and cert["dynamics"]["wind_mps"] == [0.0, -10.0, 0.0]
    assert cert["dynamics"]["max_mismatch_m"] <= 0.05  # the wind integrated, no allowance
    assert cert["clearance"]["margin_m"] == pytest.approx(23.785)


def test_replan_switches_to_each_newer_feasible_plan(tmp_path):
    scenario = _scenario_file(tmp_path, "four-cylinders-trap", duration_s=12.0, replan=True)
    res, ep = _simulate(tmp_path, scenario)
    assert res.exit_code == 0
    adopted = [c for c in ep["cycles"] if c["action"] == "adopted"]
    assert adopted and len(ep["plans"]) == 1 + len(adopted)
    assert [p["t0_s"] for p in ep["plans"][1:]] == [c["plan_t0_s"] for c in adopted]
    _check_flown_outside(ep)


@pytest.mark.parametrize("fallback", ["soft", "hard"])
def test_a_failed_shift_is_retried_from_the_reference(monkeypatch, fallback):
    """A shifted plan that Ipopt cannot repair is a bad guess, not a missing plan: the
    cycle solves again from the reference (the first fallback; on the least-penetration
    problem by default), and its time counts both solves. The plan found by the soft
    problem starts the next shift of the hard one."""
    from dataclasses import replace

    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.guess import Shift
    from avoidopt.nlp import Termination

    problem = avoidopt.compile("hemisphere")
    settings = problem.scenario.simulation.model_copy(update={"fallback": fallback})
    sim = Simulator(problem, settings, init="shift")
    first = sim.solve(problem.x0, problem.u0, 0.0)
    assert first.is_feasible and sim.latest is first
    real, real_soft = problem.solve, problem.solve_least_penetration
    times = []

    def failing_shift(*args, init=None, **kwargs):
        sol = real(*args, init=init, **kwargs)
        if isinstance(init, Shift):  # as if Ipopt had run out of iterations from it
            sol.termination = Termination.ITERATION_LIMIT
            sol.safety = replace(sol.safety, safe=False)
        times.append(sol.timings["solve_s"])
        return sol

    def soft(*args, **kwargs):
        sol = real_soft(*args, **kwargs)
        times.append(sol.timings["solve_s"])
        return sol

    monkeypatch.setattr(problem, "solve", failing_shift)
    monkeypatch.setattr(problem, "solve_least_penetration", soft)
    again = sim.solve(first.x[3], first.u[3], 1.2)
    assert again.is_feasible and again.init.startswith("shift:3 (iteration_limit")
    start = "soft reference" if fallback == "soft" else "reference"
    assert again.init.endswith(f"then {start}") and len(times) == 2
    assert again.timings["solve_s"] == pytest.approx(sum(times))  # the cycle spent both
    assert sim.latest is again
    monkeypatch.setattr(problem, "solve", real)
    third = sim.solve(again.x[3], again.u[3], 2.4)
    assert third.is_feasible and third.init == "shift:3"


def test_no_late_plan_is_ever_flown(tmp_path):
    """With too small a budget most solves are late: none of their plans is flown, no late
    probe counts as a failure signal, and every miss is counted."""
    scenario = _scenario_file(tmp_path, "four-cylinders-trap", duration_s=12.0,
                              deadline_iterations=24)
    res, ep = _simulate(tmp_path, scenario)
    cycles = ep["cycles"]
    assert ep["deadline"] == {"mode": "iterations", "deadline_s": 1.2, "iterations": 24}
    assert ep["deadline_misses"] == sum(c["late"] for c in cycles) > 0
    # a late cycle that took over flew the backstop's escape, not its own late plan
    assert not [c for c in cycles if c["adopted"] and c["late"]
                and not (c["backstop"] or {}).get("engaged")]
    assert all(c["iterations"] <= 24 for c in cycles)
    for c in cycles:  # a late trigger cycle flies the backstop's escape, never its plan
        if c["late"] and c["action"].startswith("trigger"):
            assert c["action"].startswith("trigger: backstop") and c["backstop"]["engaged"]
    assert len(ep["plans"]) == sum(c["adopted"] for c in cycles)
    for trig, plan in zip(ep["triggers"], ep["plans"], strict=False):
        if trig["plan_from"] == "backstop":
            assert plan["status"].startswith("backstop")


def test_deadline_none_keeps_every_plan_and_counts_late_ones(tmp_path):
    scenario = _scenario_file(tmp_path, "four-cylinders-trap", duration_s=12.0,
                              deadline="none", deadline_s=0.001)
    res, ep = _simulate(tmp_path, scenario)
    assert ep["deadline_misses"] == len(ep["cycles"])  # nothing finishes in 1 ms
    assert ep["trigger_time_s"] is not None and ep["cycles"][0]["iterations"] > 0
    assert sum(c["adopted"] for c in ep["cycles"]) == len(ep["plans"]) >= 1
    _check_flown_outside(ep)


@pytest.mark.parametrize("fallback", ["soft", "hard"])
def test_a_trap_the_reference_cannot_solve_is_solved_by_a_fallback(fallback):
    """One of the randomised traps (trap-encounters, case 63, rounded): from the reference
    the hard problem fails, yet a plan exists. The least-penetration problem finds it from
    the same reference; the hard fallbacks need a turn."""
    from avoidopt.control.loop import Simulator
    from avoidopt.scenario import load_scenario, scenario_with

    cyl = [([1722.4, 32.3], 249.3), ([1375.6, 679.6], 183.2), ([1379.6, -672.1], 243.8),
           ([2787.3, 317.5], 287.2)]
    sc = scenario_with(load_scenario("four-cylinders-trap"), {
        "initial_state": {"yc_m": 71.5, "chi_deg": 4.0, "V_mps": 120.6},
        "prohibited_volumes": [{"name": n, "kind": "cylinder", "center_xy_m": c, "radius_m": r}
                               for n, (c, r) in zip(("ahead", "left", "right", "beyond"),
                                                    cyl, strict=True)]})
    import avoidopt

    problem = avoidopt.compile(sc)
    assert not problem.solve(init="reference", soft_fallback=False).is_feasible
    settings = problem.scenario.simulation.model_copy(update={"fallback": fallback})
    sol = Simulator(problem, settings, init="reference").solve(problem.x0, problem.u0, 0.0)
    assert sol.is_feasible and sol.init.startswith("reference (")
    if fallback == "soft":
        assert sol.init.endswith("then soft reference") and max(sol.slack.values()) <= 1e-6
    else:
        assert "turn:" in sol.init and sol.slack is None


def test_the_soft_probe_answers_no_before_the_deadline(tmp_path):
    """At the trigger, the state one cycle on has no plan. The soft probe says so from
    every start, each a converged least penetration above the slack tolerance, well
    inside the budget; the hard probe with hard fallbacks finds no plan either, but some
    of its starts run out of iterations (with Ipopt's bound push 0.01 all of them did,
    and it spent the whole budget). Both fire at the same cycle."""
    fired = {}
    for kind in ("soft", "hard"):
        (tmp_path / kind).mkdir()
        # the trigger comes in the first cycles (iteration deadlines): later ones ask nothing
        scenario = _scenario_file(tmp_path / kind, "four-cylinders-trap", duration_s=4.0,
                                  deadline_iterations=500, trigger={"probe": kind},
                                  fallback=kind)
        _, ep = _simulate(tmp_path / kind, scenario)
        fired[kind] = next(c for c in ep["cycles"] if c["action"] == "trigger")
        _check_flown_outside(ep)
    soft, hard = fired["soft"]["probe"], fired["hard"]["probe"]
    assert fired["soft"]["plan_t0_s"] == pytest.approx(fired["hard"]["plan_t0_s"])
    assert soft["kind"] == "soft" and not soft["late"] and soft["status"] == "infeasible"
    assert soft["penetration"] > 1e-6
    for start in ("soft reference (infeasible", "soft turn:1 (infeasible", "soft turn:-1"):
        assert start in soft["init"]
    assert hard["kind"] == "hard" and hard["status"] != "optimal"
    assert "iteration_limit" in hard["init"] and "iteration_limit" not in soft["init"].split(
        "then", 1)[1]  # past the shifted start, every soft start converged


def _trap_130(tmp_path, **simulation):
    """Trap 130 of trap-encounters (rounded): from the first cycle no plan keeps the
    clearance around every cylinder."""
    data = yaml.safe_load((ROOT / "scenarios" / "four-cylinders-trap.yaml").read_text())
    cyl = [([1456.9, -38.8], 211.6), ([1460.2, 455.9], 235.4), ([1595.2, -674.3], 249.8),
           ([2845.9, 143.8], 249.0)]
    for pv, (c, r) in zip(data["prohibited_volumes"], cyl, strict=True):
        pv.update(center_xy_m=c, radius_m=r)
    data["initial_state"].update(yc_m=-52.2, chi_deg=3.4, V_mps=139.3)
    data.setdefault("simulation", {}).update(
        {"deadline": "iterations", "deadline_iterations": 300, "duration_s": 6.0,
         **simulation})
    path = tmp_path / "trap-130.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("fallback", ["soft", "hard", "hard-no-backstop"])
def test_with_no_plan_the_first_cycle_flies_the_least_penetration(tmp_path, fallback):
    """Where no plan exists, the soft fallbacks say so inside the first cycle's budget and
    the override flies their plan of least penetration at once; the hard fallbacks spend
    the budget without an answer, and the backstop's escape is flown (without the
    backstop, the pilot flies on into the trap)."""
    backstop = fallback != "hard-no-backstop"
    # the first cycle is what is asked about: two cycles, not five
    _, ep = _simulate(tmp_path, _trap_130(tmp_path, fallback=fallback.split("-")[0],
                                          backstop=backstop, duration_s=2.5))
    first = ep["cycles"][0]
    if not backstop:
        assert first["late"] and first["action"] == "trigger due, plan late: the pilot flies on"
        return
    if fallback == "hard":
        assert first["late"] and first["action"].startswith("trigger: backstop")
        assert first["backstop"]["engaged"] and ep["triggers"][0]["plan_from"] == "backstop"
        assert ep["backstop"]["engagements"][0]["t_s"] == pytest.approx(1.2)
        return
    assert not first["late"] and first["action"] == "trigger without a plan"
    assert first["status"] == "infeasible" and "soft reference (infeasible" in first["init"]
    assert first["probe"]["status"] == "not run" and not first["probe"]["late"]
    trigger = ep["triggers"][0]
    assert trigger["t_s"] == pytest.approx(1.2) and trigger["plan_from"] == "solve"
    assert trigger["plan_status"] == "infeasible"
    plan = ep["plans"][0]
    assert plan["t0_s"] == pytest.approx(1.2)


def test_a_late_trigger_cycle_flies_the_plan_its_probe_found(tmp_path, monkeypatch):
    """The cycle before the trigger probed the trigger cycle's state and found a plan
    before its deadline. When the trigger cycle's own solve comes late, that plan is
    flown (it starts from the same state); without it the pilot would fly on."""
    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario

    problem = avoidopt.compile(load_scenario(_scenario_file(  # it triggers within 4 s
        tmp_path, "four-cylinders-trap", duration_s=4.0, deadline_iterations=500)))
    fired = Simulator(problem).run()
    s = fired.trigger_time_s
    assert s is not None and fired.triggers[0]["plan_from"] == "solve"

    def run(ready: bool):
        sim = Simulator(problem)
        solve = sim.solve

        def late_at_trigger(x, u, t0_s, keep=True, budget=None):
            sol = solve(x, u, t0_s, keep=keep, budget=budget)
            if abs(t0_s - s) < 1e-9 and budget is not None:
                budget.answered = False  # as if it had come after the deadline
            return sol

        monkeypatch.setattr(sim, "solve", late_at_trigger)
        if not ready:
            monkeypatch.setattr(sim, "_ready_at", lambda *args: None)
        return sim.run()

    ep = run(ready=True)
    cyc = next(c for c in ep.cycles if abs(c.plan_t0_s - s) < 1e-9)
    assert cyc.late and cyc.adopted
    assert cyc.action == "trigger: the plan the last cycle's probe found"
    assert ep.trigger_time_s == pytest.approx(s) and ep.triggers[0]["plan_from"] == "probe"
    plan = ep.plans[0]
    assert plan.sol.is_feasible and plan.start_s == pytest.approx(s)
    before = ep.cycles[ep.cycles.index(cyc) - 1]
    assert before.probe["status"] == "optimal" and not before.probe["late"]
    assert before.probe["t0_s"] == pytest.approx(s)
    flown = np.array(ep.flown.x)
    at_s = flown[np.argmin(np.abs(np.array(ep.flown.t) - s))]
    assert np.allclose(at_s, plan.nodes[0], atol=1e-2)
    _check_flown_outside(json.loads(json.dumps(build_episode_record(ep), default=float)))

    ep = run(ready=False)  # no plan in hand: the backstop's escape is flown
    cyc = next(c for c in ep.cycles if abs(c.plan_t0_s - s) < 1e-9)
    assert cyc.action.startswith("trigger: backstop") and cyc.adopted
    assert ep.triggers[0]["plan_from"] == "backstop" and ep.clearance["safe"]

    # without the backstop, the paper's loop: the pilot flies on
    off = problem.scenario.simulation.model_copy(update={"backstop": False})
    sim = Simulator(problem, off)
    solve = sim.solve

    def late(x, u, t0_s, keep=True, budget=None):
        sol = solve(x, u, t0_s, keep=keep, budget=budget)
        if abs(t0_s - s) < 1e-9 and budget is not None:
            budget.answered = False
        return sol

    monkeypatch.setattr(sim, "solve", late)
    monkeypatch.setattr(sim, "_ready_at", lambda *args: None)
    ep = sim.run()
    cyc = next(c for c in ep.cycles if abs(c.plan_t0_s - s) < 1e-9)
    assert cyc.action == "trigger due, plan late: the pilot flies on" and not cyc.adopted


def test_a_cycle_that_lost_the_processor_is_counted_as_starved(tmp_path, monkeypatch):
    """A solve that waits (here: sleeps, as when the host takes the CPU) past the wall
    deadline is late, and its record shows it had the processor for a fraction of the
    time; a cycle that computed all along is not starved."""
    import time

    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.records.episode import build_episode_record, starved
    from avoidopt.scenario import load_scenario

    problem = avoidopt.compile(load_scenario(_scenario_file(
        tmp_path, "four-cylinders-trap", duration_s=2.4, deadline="wall", deadline_s=1.2)))
    calls: list[int] = []

    def slow_first(solve):
        def wrapped(*args, **kwargs):
            if not calls:
                time.sleep(1.3)
            calls.append(1)
            return solve(*args, **kwargs)
        return wrapped

    for name in ("solve", "solve_least_penetration"):  # whichever the first cycle runs
        monkeypatch.setattr(problem, name, slow_first(getattr(problem, name)))
    rec = build_episode_record(Simulator(problem).run())
    first = rec["cycles"][0]
    # its late plan is not flown (the threat is known and the probe had no time: the
    # backstop's escape is)
    assert first["late"] and (not first["adopted"] or first["backstop"]["engaged"])
    assert first["wall_s"] > 1.3 and first["cpu_s"] < 0.5 * first["wall_s"]
    assert starved(first) and rec["deadline_misses_starved"] >= 1
    assert rec["deadline_misses_starved"] <= rec["deadline_misses"]
    busy = {**first, "cpu_s": first["wall_s"]}  # the same cycle, had it computed all along
    assert not starved(busy) and not starved({**first, "late": False})


def test_an_episode_freezes_the_heap_it_found_and_unfreezes_it():
    """Inside an episode what existed before it is out of the collector's full passes;
    afterwards it is not; objects a caller froze stay frozen."""
    import gc

    from avoidopt.control.loop import settled_heap

    assert gc.get_freeze_count() == 0
    with settled_heap():
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        with settled_heap():
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()


@pytest.mark.parametrize("share", [None, 0.6])
def test_each_solve_keeps_back_what_it_needs_beside_ipopt(monkeypatch, share):
    """Ipopt's wall limit of each solve is its share of what is left of the deadline
    (``simulation.first_guess_share`` for the configured guess) less the reserve: the
    largest time outside Ipopt and per iteration of the solves before."""
    import time

    import avoidopt
    from avoidopt.control.budget import RESERVE_DEFAULT_S, RESERVE_MAX_SHARE
    from avoidopt.control.loop import Simulator

    problem = avoidopt.compile("hemisphere")
    # the sequential loop's account (a race's wall time also holds the helper's start)
    settings = problem.scenario.simulation.model_copy(update={"second_guess": "none"})
    if share is not None:
        settings = settings.model_copy(update={"first_guess_share": share})
    sim = Simulator(problem, settings=settings, init="reference")
    first = sim.settings.first_guess_share
    assert first == (share or 0.25)
    real = problem.solve
    seen = []

    def timed(*args, options=None, **kwargs):
        start = time.perf_counter()
        sol = real(*args, options=options, **kwargs)
        seen.append((options["max_wall_time"], time.perf_counter() - start, sol))
        return sol

    monkeypatch.setattr(problem, "solve", timed)
    assert sim.reserve.seconds() == pytest.approx(sum(RESERVE_DEFAULT_S))
    budget = sim.budget()
    assert budget.reserve_s == pytest.approx(sum(RESERVE_DEFAULT_S))
    sim.solve(problem.x0, problem.u0, 0.0, budget=budget)
    assert len(seen) == 1 and seen[0][2].is_feasible
    limit, wall, sol = seen[0]
    assert limit == pytest.approx(first * budget.seconds - sum(RESERVE_DEFAULT_S))
    ipopt_s = sol.timings["solve_s"]
    assert 0.0 < wall - ipopt_s < wall
    # the loop's own clock of the solve: its time outside Ipopt, plus Ipopt's per iteration
    assert sim.reserve.seconds() == pytest.approx(
        min(budget.spent_s - ipopt_s + ipopt_s / sol.iterations,
            RESERVE_MAX_SHARE * budget.seconds))
    reserve = sim.reserve.seconds()
    budget = sim.budget()
    sim.solve(sol.x[3], sol.u[3], 1.2, budget=budget)
    assert seen[1][0] == pytest.approx(first * budget.seconds - reserve)
    # a solve that spent seconds outside Ipopt (a rebuild) leaves the next ones time
    sim.reserve.note(5.0 + sol.timings["solve_s"], sol)
    assert sim.reserve.seconds() == pytest.approx(RESERVE_MAX_SHARE * budget.seconds)


def test_no_solve_starts_with_less_than_its_reserve_left():
    from avoidopt.control.budget import Budget

    budget = Budget("wall", 1.2, 0, reserve_s=0.05, spent_s=1.1)
    assert not budget.exhausted and not budget.late
    assert budget.options()["max_wall_time"] == pytest.approx(0.05)
    budget.spent_s = 1.16  # 40 ms left, 50 ms needed beside Ipopt
    assert budget.exhausted and not budget.late
