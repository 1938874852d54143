"""A certificate that cannot be fooled: doctored records are rejected (issue 11)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from avoidopt.verify import certify
from tests.conftest import ROOT


def _verify(tmp_path, record, *extra):
    path = tmp_path / "result.json"
    path.write_text(json.dumps(record))
    return subprocess.run([sys.executable, "-m", "avoidopt", "verify", str(path), *extra],
                          capture_output=True, text=True)


def test_the_honest_record_passes_with_and_without_its_scenario(solved, tmp_path):
    _, _, rec = solved("hemisphere-cylinder")
    assert certify(rec)["passed"]
    cert = certify(rec, scenario=str(ROOT / "scenarios" / "hemisphere-cylinder.yaml"))
    assert cert["passed"], cert
    assert set(cert["clearance"]["pvs"]) == {"dome", "mast"}
    assert _verify(tmp_path, rec, "--scenario",
                   str(ROOT / "scenarios" / "hemisphere-cylinder.yaml")).returncode == 0


def test_a_node_moved_inside_a_pv_is_rejected(solved, tmp_path):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    dome = next(pv for pv in bad["prohibited_volumes"] if pv["name"] == "dome")
    k = 25
    for axis, value in zip(("xc", "yc", "zc"), np.asarray(dome["center"]) + [0, 0, 120.0],
                           strict=True):
        bad["trajectory"][axis][k] = float(value)
    cert = certify(bad)
    assert not cert["passed"]
    assert cert["clearance"]["pvs"]["dome"]["min_m"] < 0  # inside, by its depth
    assert not cert["nodes"]["dome"]["passed"]
    res = _verify(tmp_path, bad, "--scenario", str(ROOT / "scenarios" / "hemisphere.yaml"))
    assert res.returncode == 1, res.stdout


def test_a_banked_terminal_input_is_rejected(solved, tmp_path):
    """u_f banked 8 deg: the end state turns, the terminal ray is not the path flown."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bank = float(np.radians(8.0))
    bad["terminal_input"][1] = bank
    bad["trajectory"]["mu"][-1] = bank
    cert = certify(bad)
    assert not cert["steady"]["passed"]
    assert abs(cert["steady"]["chi_dot_rps"]) > 1e-3
    assert not cert["passed"]
    assert _verify(tmp_path, bad).returncode == 1


def test_a_pv_removed_from_the_record_is_caught_with_the_scenario(solved, tmp_path):
    _, _, rec = solved("hemisphere-cylinder")
    bad = copy.deepcopy(rec)
    bad["prohibited_volumes"] = [pv for pv in bad["prohibited_volumes"] if pv["name"] != "mast"]
    assert certify(bad)["passed"]  # on its own the record cannot know
    cert = certify(bad, scenario=str(ROOT / "scenarios" / "hemisphere-cylinder.yaml"))
    assert cert["scenario"]["missing_from_record"] == ["mast"]
    assert not cert["passed"]
    res = _verify(tmp_path, bad, "--scenario",
                  str(ROOT / "scenarios" / "hemisphere-cylinder.yaml"))
    assert res.returncode == 1 and "mast" in res.stdout


def test_a_plan_through_a_pv_the_record_never_saw_fails_against_the_scenario(solved, tmp_path):
    """The record is honest about its own PVs; the scenario has one more, on the path."""
    _, sol, rec = solved("hemisphere")
    p = sol.x[30, :3]
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    text += (f"  - {{name: hidden, kind: ball, center_m: [{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}], "
             "radius_m: 60}\n")
    scenario = tmp_path / "more.yaml"
    scenario.write_text(text)
    cert = certify(rec, scenario=str(scenario))
    assert cert["clearance"]["pvs"]["hidden"]["min_m"] < 0
    assert cert["scenario"]["missing_from_record"] == ["hidden"]
    assert not cert["passed"]


def test_clearance_below_the_margin_is_rejected(solved):
    """A record that asks for more clearance than its plan keeps fails."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["safety"]["margin_m"] = 40.0  # asks for more than the plan keeps (25 m)
    cert = certify(bad)
    assert not cert["clearance"]["passed"] and not cert["passed"]


def test_a_larger_defect_than_claimed_is_rejected(solved):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["safety"]["defect_m"] = 1e-6
    assert not certify(bad)["defect"]["passed"]


@pytest.mark.parametrize("kind", ["ball", "box", "cylinder", "polytope", "prism"])
def test_scenario_regions_agree_with_the_recorded_atoms(kind, tmp_path):
    """The verifier's own sets from the scenario and the loader's canonical atoms give the
    same distances (two independent lowerings of one description)."""
    import avoidopt
    from avoidopt.verify.distance import distances
    from avoidopt.verify.regions import from_record, from_scenario

    specs = {
        "ball": "{name: s, kind: ball, center_m: [900, 200, 300], radii_m: [150, 80, 60], "
                "p: 4, yaw_deg: 30, pitch_deg: 10}",
        "box": "{name: s, kind: box, center_m: [900, 200, 300], size_m: [200, 100, 300], "
               "yaw_deg: 25, roll_deg: 5}",
        "cylinder": "{name: s, kind: cylinder, center_xy_m: [900, 200], radius_m: 90, "
                    "base_z_m: 50, height_m: 300}",
        "polytope": "{name: s, kind: polytope, A: [[1,0,0],[-1,0,0],[0,1,0],[0,-1,0],[0,0,1],"
                    "[0,0,-1],[1,1,1]], b: [1000, -800, 300, -100, 400, -200, 1500], "
                    "yaw_deg: 15}",
        "prism": "{name: s, kind: prism, footprint_xy_m: [[800, 100], [1000, 120], [950, 300],"
                 " [820, 260]], base_z_m: 20, height_m: 250}",
    }
    path = tmp_path / "s.yaml"
    path.write_text("initial_state: {zc_m: 300, V_mps: 130}\nprohibited_volumes:\n  - "
                    + specs[kind] + "\n")
    sc = avoidopt.load_scenario(path)
    ours, _ = from_scenario(str(path))
    theirs = from_record(sc.pvs[0].to_record())
    rng = np.random.default_rng(3)
    pts = ours[0].ref + rng.normal(scale=250.0, size=(40, 3))
    a = ours[0].offsets(pts, 0.0)
    d1 = distances(ours[0], a, np.zeros_like(a)).distance_m
    d2 = distances(theirs, theirs.offsets(pts, 0.0), np.zeros_like(a)).distance_m
    outside = d1 > 1e-3
    assert outside.sum() > 10
    assert np.allclose(d1[outside], d2[outside], atol=1e-3)


def test_a_record_claiming_node_only_safety_still_has_its_path_checked(solved):
    """Setting ``safety.between_nodes: false`` in a record does not switch off the path:
    a chord through the dome fails (a node-only plan that cuts a corner fails too)."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["safety"]["between_nodes"] = False
    dome = next(pv for pv in bad["prohibited_volumes"] if pv["name"] == "dome")
    c, r = np.asarray(dome["center"]), 250.0
    tr = bad["trajectory"]
    # two nodes either side of the dome's top, each just outside it: the chord between
    # them crosses the dome
    k = 25
    for n, dy in ((k, -0.75), (k + 1, 0.75)):
        p = c + np.array([0.0, dy * r, 0.72 * r])
        tr["xc"][n], tr["yc"][n], tr["zc"][n] = (float(v) for v in p)
    assert certify(bad)["nodes"]["dome"]["passed"]  # both nodes are outside
    cert = certify(bad)
    assert cert["clearance"]["pvs"]["dome"]["chords_m"] < 0
    assert not cert["passed"]


def test_trajectory_times_must_be_the_scenario_horizon(solved):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["trajectory"]["t"] = [2.0 * t for t in bad["trajectory"]["t"]]
    cert = certify(bad, scenario=str(ROOT / "scenarios" / "hemisphere.yaml"))
    assert not cert["scenario"]["horizon_matches"] and not cert["passed"]
