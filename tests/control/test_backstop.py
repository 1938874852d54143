"""The recovery backstop: escapes flown and checked, engaged when the NLP is late."""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from avoidopt.cli import app
from avoidopt.verify.distance import distances
from avoidopt.verify.regions import from_scenario
from tests.conftest import ROOT

runner = CliRunner()


def _independent_clearance(scenario, flown) -> float:
    """Least distance (m) from the flown path's chords to the scenario's PVs, by the
    verifier's conic programs (Clarabel), not the closed forms the product uses."""
    regions, _ = from_scenario(str(scenario))
    p = np.column_stack([flown["xc"], flown["yc"], flown["zc"]])
    best = np.inf
    for r in regions:
        d = distances(r, p[:-1] - r.ref, np.diff(p, axis=0))
        assert d.solved
        best = min(best, float(d.distance_m.min()))
    return best


def _scenario(tmp_path, name, **simulation):
    data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    data.setdefault("simulation", {}).update({"deadline": "iterations", **simulation})
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_every_escape_keeps_the_envelope_and_the_best_clears_the_dome():
    """From the hemisphere's start every escape stays within the scenario's bounds and
    rates; the best clears the dome, and flown on the true dynamics (SciPy) from its
    nodes it keeps the clearance asked, by the conic check."""
    import avoidopt
    from avoidopt.aircraft.simulate import fly
    from avoidopt.control.backstop import Backstop, scene_clearance
    from avoidopt.scenario import load_scenario

    problem = avoidopt.compile(load_scenario(ROOT / "scenarios" / "hemisphere.yaml"))
    d = problem.scene
    lib = Backstop(d, scene_clearance(problem)).assess([(d.x0, d.u0, 0.0)])[0]
    assert all(a.envelope for a in lib.escapes)
    for a in lib.escapes:
        du = np.abs(np.diff(np.vstack([d.u0, a.inputs]), axis=0))
        assert np.all(du <= d.u_rate * d.dt_s + 1e-12)
        assert np.all(np.abs(np.diff(a.nodes[:, 3])) <= d.gamma_rate_rps * d.dt_s + 1e-9)
    best = lib.best
    assert best.clears and best.clearance_m >= d.margin_m
    assert {a.escape.name for a in lib.escapes if not a.clears} >= {"straight"}
    path = []
    for k, u in enumerate(best.inputs):
        xs = fly(d.aircraft, best.nodes[k], u, d.dt_s, np.linspace(0, d.dt_s, 9))[1]
        assert np.linalg.norm(xs[-1, :3] - best.nodes[k + 1, :3]) < 1e-3
        path.append(xs[:-1])
    flown = np.vstack(path)
    regions, _ = from_scenario(str(ROOT / "scenarios" / "hemisphere.yaml"))
    dist = distances(regions[0], flown[:-1, :3] - regions[0].ref, np.diff(flown[:, :3], axis=0))
    assert dist.distance_m.min() >= d.margin_m


def test_late_solves_near_a_threat_engage_the_backstop_and_the_flight_keeps_clear(
        tmp_path, monkeypatch):
    """Every solve and probe late (as on a slow machine): the backstop engages at the
    first threat (a late probe is never "no signal"), says which escape and why, and the
    flown path keeps the clearance asked by the conic check."""
    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario

    scenario = _scenario(tmp_path, "four-cylinders-trap", duration_s=16.0)
    problem = avoidopt.compile(load_scenario(scenario))
    sim = Simulator(problem)
    solve, probe = sim.solve, sim.probe

    def late_solve(x, u, t0_s, keep=True, budget=None):
        sol = solve(x, u, t0_s, keep=keep, budget=budget)
        if budget is not None:
            budget.answered = False
        return sol

    def late_probe(x, u, t0_s, budget):
        sol = probe(x, u, t0_s, budget)
        budget.answered = False
        return sol

    monkeypatch.setattr(sim, "solve", late_solve)
    monkeypatch.setattr(sim, "probe", late_probe)
    ep = sim.run()
    first = next(c for c in ep.cycles if c.time_to_entry_s is not None)
    assert first.late and first.adopted and first.action.startswith("trigger: backstop")
    trig = ep.triggers[0]
    assert trig["plan_from"] == "backstop" and trig["escape"]["clears"]
    assert trig["why"] == "the NLP plan is late; the probe was late or skipped"
    record = json.loads(json.dumps(build_episode_record(ep), default=float))
    assert record["safe"] and record["backstop"]["engagements"][0]["escape"] == \
        trig["escape"]["escape"]
    margin = record["clearance"]["margin_m"]
    assert record["clearance"]["min_m"] >= margin
    assert _independent_clearance(scenario, record["flown"]) >= margin - 1e-3


def _wall_between_samples(tmp_path, **simulation):
    """A 3 m wall across the straight, level flight from the origin, standing between two
    of its 0.05 s samples (6.5 m apart at 130 m/s)."""
    from avoidopt.aircraft.simulate import fly
    from avoidopt.ocp.data import resolve
    from avoidopt.scenario import load_scenario

    data = {"name": "thin-wall", "aircraft": "b767-300",
            "initial_state": {"xc_m": 0.0, "yc_m": 0.0, "zc_m": 150.0, "gamma_deg": 0.0,
                              "chi_deg": 0.0, "V_mps": 130.0},
            "initial_input": {"mu_deg": 0.0},
            "prohibited_volumes": [{"name": "ball", "kind": "ball",
                                    "center_m": [0.0, 5000.0, 0.0], "radius_m": 10.0}],
            "simulation": {"duration_s": 6.0, "deadline": "iterations", **simulation}}
    path = tmp_path / "thin-wall.yaml"
    path.write_text(yaml.safe_dump(data))
    d = resolve(load_scenario(path))
    t = np.arange(0.0, 6.0001, 0.05)
    x = fly(d.aircraft, d.x0, d.u0, 6.0, t)[1]
    k = int(np.searchsorted(t, 3.0))
    mid = 0.5 * (x[k, :3] + x[k + 1, :3])
    data["prohibited_volumes"] = [{"name": "wall", "kind": "box", "center_m": mid.tolist(),
                                   "size_m": [3.0, 400.0, 400.0]}]
    path.write_text(yaml.safe_dump(data))
    gap = np.linalg.norm(x[k + 1, :3] - x[k, :3])
    assert gap > 6.0  # the wall's 3 m fit between the samples with room to spare
    return path, x


def test_a_thin_wall_between_two_samples_is_a_threat(tmp_path):
    """The threat test judges the reference's chords, not its samples."""
    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.scenario import load_scenario

    path, x = _wall_between_samples(tmp_path)
    problem = avoidopt.compile(load_scenario(path))
    sim = Simulator(problem)
    threat = sim.flight.time_to_entry(problem.scene.x0, problem.scene.u0, 0.0)
    assert threat is not None and threat[1] == "wall"
    assert 2.7 < threat[0] < 3.05  # within the clearance (23.8 m) just before it


def test_an_episode_through_a_thin_wall_is_not_safe(tmp_path):
    """The pilot flies through the wall (the trigger never fires: a 1 ms threshold and no
    backstop): every sample is outside it, but the chord through it is not, and
    ``simulate`` exits 1 naming the wall."""
    path, _ = _wall_between_samples(tmp_path, backstop=False,
                                    trigger={"mode": "time_to_entry", "time_to_entry_s": 0.001})
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(path), "-o", str(out), "--json"])
    assert res.exit_code == 1, res.output
    ep = json.loads((out / "episode.json").read_text())
    assert ep["trigger_time_s"] is None and not ep["safe"]
    assert ep["clearance"]["pv"] == "wall" and ep["clearance"]["min_m"] < 0.0
    assert ep["min_gauge"]["min_gauge"] > 1.0  # the samples alone would have passed it
    assert 2.95 < ep["clearance"]["t_s"] < 3.1


def test_a_cycle_message_never_reads_unknown_status():
    from types import SimpleNamespace

    from avoidopt.control.loop import _message

    sol = SimpleNamespace(message="Unknown status", status="time_limit", iterations=0)
    assert _message(sol) == "time_limit after 0 iterations"
    sol = SimpleNamespace(message="", status="infeasible", iterations=41)
    assert _message(sol) == "infeasible after 41 iterations"
    sol = SimpleNamespace(message="Converged to a locally infeasible point.",
                          status="infeasible", iterations=41)
    assert _message(sol) == sol.message


def test_an_nlp_plan_replaces_the_escape_as_soon_as_one_is_ready(tmp_path, monkeypatch):
    """Only the first threat cycle's solve and probe are late: the escape flies from there,
    and the next cycle's NLP plan, on time and passing the backstop's check, replaces it."""
    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario

    scenario = _scenario(tmp_path, "four-cylinders-trap", duration_s=12.0)
    problem = avoidopt.compile(load_scenario(scenario))
    sim = Simulator(problem)
    solve, probe = sim.solve, sim.probe
    first = {}

    def late_once(x, u, t0_s, keep=True, budget=None):
        sol = solve(x, u, t0_s, keep=keep, budget=budget)
        if budget is not None and abs(first.setdefault("t0", t0_s) - t0_s) < 1e-9:
            budget.answered = False
        return sol

    def late_probe(x, u, t0_s, budget):
        sol = probe(x, u, t0_s, budget)
        if abs(t0_s - sim.settings.cycle_s - first.get("t0", -1.0)) < 1e-9:
            budget.answered = False
        return sol

    monkeypatch.setattr(sim, "solve", late_once)
    monkeypatch.setattr(sim, "probe", late_probe)
    ep = sim.run()
    assert ep.triggers[0]["plan_from"] == "backstop"
    replaced = [c for c in ep.cycles if c.action.startswith("adopted: an NLP plan replaces")]
    assert replaced and replaced[0].adopted and not replaced[0].late
    assert replaced[0].plan_t0_s == pytest.approx(ep.triggers[0]["t_s"] + 1.2)
    record = json.loads(json.dumps(build_episode_record(ep), default=float))
    assert record["backstop"]["replaced_by_nlp"] == [pytest.approx(replaced[0].t)]
    assert record["plans"][1]["status"] == "optimal" and record["safe"]
    assert _independent_clearance(scenario, record["flown"]) >= record["clearance"]["margin_m"] \
        - 1e-3
