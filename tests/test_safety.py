"""Safety claims on cases nobody tuned for (issue 11): sound culling, recursive feasibility,
one tightening everywhere, clearance by default."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

import avoidopt
from avoidopt.guess import Shift
from avoidopt.verify import certify
from tests.conftest import ROOT, SCENARIOS

OVERSPEED = """name: overspeed
initial_state: {xc_m: 0, yc_m: 0, zc_m: 300, gamma_deg: 0, chi_deg: 0, V_mps: 235}
prohibited_volumes:
  - {name: ball, kind: ball, center_m: [4400, 0, 300], radius_m: 100}
"""


def _slot_of(row: str) -> str | None:
    """The slot a row's index names (``terminal_ray_direction[slot20]``: ``slot20``)."""
    found = re.search(r"\b(slot\d+)\b", row)
    return found.group(1) if found else None


@pytest.mark.parametrize("path", [p for p in SCENARIOS if p.stem != "manhattan-midtown"],
                         ids=lambda p: p.stem)
def test_shifted_plan_is_feasible_for_the_next_problem(path):
    """Recursive feasibility: flown for 1 to 3 intervals, the plan shifted and extended
    along its terminal ray under u_f (trimmed again at the new end node) satisfies every
    row of the next problem to 1e-6, or to the first solve's own largest residual where
    that is larger (a shifted row is a row of that solve: shifting adds nothing to it).

    A slot that holds another PV than in the first solve (the active set grew about the
    new state: ridge's terrain) starts at separating duals, which need not satisfy its
    rows: the theorem is about the rows the first solve had, and only those are held to it.
    """
    problem = avoidopt.compile(path)
    first = problem.solve()
    assert first.status == "optimal"
    nlp = problem.nlp
    pv, xv = nlp.param_values(), nlp.primal_values()
    g = np.asarray(nlp.fn_g(xv, pv)).ravel()
    lbg, ubg = nlp.constraint_bounds(pv)
    allowed = max(1e-6, float(np.max(np.maximum(lbg - g, g - ubg))))
    dt = problem.data.dt_s
    for k in (1, 2, 3):
        problem.set_state(first.x[k], first.u[k], first.t0_s + k * dt)
        assert problem.initialise(Shift(first, k * dt)) == f"shift:{k}"
        nlp = problem.nlp
        pv, xv = nlp.param_values(), nlp.primal_values()
        g = np.asarray(nlp.fn_g(xv, pv)).ravel()
        lbg, ubg = nlp.constraint_bounds(pv)
        lbx, ubx = nlp.variable_bounds()
        rows = np.maximum(lbg - g, g - ubg)
        joined = {pv.name for pv in problem._moved_slots(first)}
        rows[[k for k, c in enumerate(nlp.constraints) if _slot_of(c.name) in joined]] = 0.0
        worst = int(np.argmax(rows))
        assert rows[worst] <= allowed, (k, rows[worst], nlp.constraints[worst].name)
        assert max(np.max(lbx - xv), np.max(xv - ubx)) <= 1e-6


def test_overspeed_start_keeps_the_ball_in_the_model_and_clears_it(tmp_path):
    """235 m/s at 300 m, a 100 m ball 4.4 km ahead: the widened envelope reaches it."""
    scenario = tmp_path / "overspeed.yaml"
    scenario.write_text(OVERSPEED)
    problem = avoidopt.compile(scenario)
    assert "V" in problem.envelope.widened
    assert problem.reach_m > 4400.0 - 100.0
    assert [pv.name for pv in problem.data.pvs] == ["ball"]
    # the widened speed needs a larger sagitta bound than the nominal 1.40 m
    assert problem.tightening.sagitta_m > 1.9
    sol = problem.solve()
    assert sol.status == "optimal"
    from avoidopt.records import build_record

    rec = build_record(sol)
    cert = certify(rec, scenario=str(scenario))
    assert cert["passed"], cert["clearance"]
    assert cert["clearance"]["pvs"]["ball"]["min_m"] >= 0.5 * 47.57 - 0.01


def test_a_culled_pv_the_plan_comes_near_is_put_back(monkeypatch, tmp_path):
    """Culling is a guess: with a reach radius far too small, the post-solve check of nodes,
    chords and ray against the left-out PVs puts the dome back and solves again."""
    import avoidopt.compiled as compiled_mod

    monkeypatch.setattr(compiled_mod, "reach_radius_m", lambda *a, **k: 10.0)
    problem = avoidopt.compile(ROOT / "scenarios" / "hemisphere.yaml")
    assert problem.culling.kept == ()  # the dome was left out
    sol = problem.solve()
    assert sol.culling.added == ("dome",)
    assert [pv.name for pv in problem.data.pvs] == ["dome"]
    from avoidopt.records import build_record

    rec = build_record(sol)
    assert rec["certificate"]["passed"]
    assert rec["prohibited_volumes"][0]["in_model"]


def test_culled_pvs_are_listed_in_the_record(solved):
    """Every PV of the scenario is in the record; culled ones say why, with their gauge."""
    path = ROOT / "scenarios" / "hemisphere.yaml"
    text = path.read_text() + ("  - {name: far, kind: ball, center_m: [90000, 0, 300], "
                               "radius_m: 100}\n")
    import tempfile
    from pathlib import Path

    from avoidopt.records import build_record

    with tempfile.TemporaryDirectory() as d:
        scenario = Path(d) / "far.yaml"
        scenario.write_text(text)
        problem = avoidopt.compile(scenario)
        rec = build_record(problem.solve())
        by_name = {pv["name"]: pv for pv in rec["prohibited_volumes"]}
        assert set(by_name) == {"dome", "far"}
        assert not by_name["far"]["in_model"] and "reason" in by_name["far"]["culled"]
        assert by_name["far"]["min_gauge"] > 100
        cert = certify(rec, scenario=str(scenario))
        assert cert["passed"] and not cert["clearance"]["pvs"]["far"]["exact"]


def test_no_safety_section_keeps_half_the_span(solved):
    """Default clearance: half the 767's 47.57 m span at nodes, chords and terminal ray."""
    problem, _, rec = solved("hemisphere")
    assert problem.scenario.safety.margin_m is None
    assert rec["safety"]["margin_m"] == pytest.approx(0.5 * 47.57)
    cl = rec["certificate"]["clearance"]
    assert cl["passed"] and cl["achieved_m"] >= 0.5 * 47.57 - 0.01
    assert rec["safety"]["clearance_achieved_m"] == pytest.approx(cl["achieved_m"])


def test_tightening_follows_the_integrator():
    """The integrator's defect is part of the clearance: Euler at N = 20 needs metres."""
    from avoidopt.ocp.envelope import envelope
    from avoidopt.ocp.tightening import tightening

    problem = avoidopt.compile(ROOT / "scenarios" / "hemisphere.yaml")
    d = problem.scene
    env = envelope(d, d.x0, d.u0)
    euler = tightening(d.aircraft, 1.0, "euler", env, 0.0, True)
    rk2 = tightening(d.aircraft, 0.4, "rk2", env, 0.0, True)
    assert euler.defect_m > 2.65  # the defect seen on a real Euler plan, per interval
    assert rk2.defect_m < 0.2
    assert problem.model.clearance_m.value == pytest.approx(problem.tightening.clearance_m)


def test_aircraft_from_a_file_writes_and_verifies_its_record(tmp_path):
    """A scenario whose aircraft is a path: the record carries the aircraft data."""
    model = (ROOT / "models" / "b767-300.yaml").read_text().replace("id: b767-300", "id: my-767")
    (tmp_path / "my-767.yaml").write_text(model)
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text().replace(
        "aircraft: b767-300", "aircraft: my-767.yaml")
    (tmp_path / "s.yaml").write_text(text)
    res = subprocess.run([sys.executable, "-m", "avoidopt", "solve", str(tmp_path / "s.yaml"),
                          "-o", str(tmp_path / "out")], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    res = subprocess.run([sys.executable, "-m", "avoidopt", "verify",
                          str(tmp_path / "out" / "result.json")], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("field, value", [("horizon.tf_s", "1e300"),
                                          ("initial_state.V_mps", "1e12")])
def test_absurd_physical_values_are_input_errors(tmp_path, field, value):
    section, key = field.split(".")
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    if section == "horizon":
        text = text.replace("tf_s: 20.0", f"tf_s: {value}")
    else:
        text = text.replace("V_mps: 130.0", f"V_mps: {value}")
    (tmp_path / "s.yaml").write_text(text)
    res = subprocess.run([sys.executable, "-m", "avoidopt", "solve", str(tmp_path / "s.yaml")],
                         capture_output=True, text=True)
    assert res.returncode == 2
    lines = [ln for ln in (res.stdout + res.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in res.stderr
