"""A certificate that cannot be fooled: doctored records are rejected (issue 11)."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidopt.cli import app
from avoidopt.verify import certify
from tests.conftest import ROOT


def _verify(tmp_path, record, *extra):
    """``avoidopt verify`` of the record, written to a file (in-process: the CLI's own code;
    ``tests/test_safety.py`` runs the command in its own process)."""
    path = tmp_path / "result.json"
    path.write_text(json.dumps(record))
    return CliRunner().invoke(app, ["verify", str(path), *extra])


def test_the_honest_record_passes_with_and_without_its_scenario(solved, tmp_path):
    _, _, rec = solved("hemisphere-cylinder")
    assert certify(rec)["passed"]
    cert = certify(rec, scenario=str(ROOT / "scenarios" / "hemisphere-cylinder.yaml"))
    assert cert["passed"], cert
    assert set(cert["clearance"]["pvs"]) == {"dome", "mast"}
    assert _verify(tmp_path, rec, "--scenario",
                   str(ROOT / "scenarios" / "hemisphere-cylinder.yaml")).exit_code == 0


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
    assert res.exit_code == 1, res.stdout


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
    assert _verify(tmp_path, bad).exit_code == 1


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
    assert res.exit_code == 1 and "mast" in res.stdout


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


# ---- issue 34: records doctored past what the certificate used to trust ----

def test_a_second_pv_of_the_same_name_on_the_path_is_rejected(solved, tmp_path):
    """Results are kept by name: a namesake on the path would overwrite the first."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    dome = bad["prohibited_volumes"][0]
    on_path = copy.deepcopy(dome)
    k = 25
    on_path["center"] = [rec["trajectory"][a][k] for a in ("xc", "yc", "zc")]
    bad["prohibited_volumes"].insert(0, on_path)  # first, so the far one wins by name
    cert = certify(bad)
    assert not cert["passed"] and cert["record"]["duplicate_pv_names"] == ["dome"]
    assert _verify(tmp_path, bad).exit_code == 1


def test_an_inverted_terminal_input_is_rejected(solved, tmp_path):
    """Steady flight is checked under terminal_input: it must be the last node's input."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["terminal_input"][1] = float(np.pi)  # bank 180 deg
    cert = certify(bad)
    assert not cert["passed"] and not cert["record"]["terminal_input_is_last_input"]
    # and set in the last row too, the bounds see it
    bad["trajectory"]["mu"][-1] = float(np.pi)
    cert = certify(bad)
    assert not cert["passed"] and not cert["limits"]["bounds"]["passed"]
    assert cert["limits"]["bounds"]["where"] == f"input {len(rec['trajectory']['t']) - 1} mu high"


@pytest.mark.parametrize("margin", [-1000.0, None, "24"], ids=["negative", "missing", "text"])
def test_a_negative_or_missing_margin_is_rejected(solved, tmp_path, margin):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    if margin is None:
        del bad["safety"]["margin_m"]
    else:
        bad["safety"]["margin_m"] = margin
    cert = certify(bad)
    assert not cert["passed"] and not cert["margin"]["passed"]
    assert _verify(tmp_path, bad).exit_code == 1


def test_a_record_without_limits_is_rejected(solved):
    """Deleting the limits used to skip the bounds, rates and dynamics checks."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    del bad["limits"]
    cert = certify(bad)
    assert not cert["passed"] and cert["limits"] == {"passed": False,
                                                     "reason": "the record has no limits"}


def test_a_huge_p_norm_ball_is_refused_at_input_and_survived_in_a_record(tmp_path, solved):
    from avoidopt.errors import ScenarioError
    from avoidopt.scenario import load_scenario

    path = tmp_path / "p.yaml"
    path.write_text("initial_state: {xc_m: 0, zc_m: 150, V_mps: 130}\nprohibited_volumes:\n"
                    "  - {name: b, kind: ball, center_m: [1500, 0, 150], radius_m: 100, "
                    "p: 3000}\n")
    with pytest.raises(ScenarioError, match="p above 64 is refused"):
        load_scenario(path)
    # a record carrying one anyway: the verifier answers (a bound, not a crash)
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    far = copy.deepcopy(bad["prohibited_volumes"][0])
    far["name"], far["center"] = "far", [1500.0, 3000.0, 150.0]
    far["atoms"] = [{"norm": "3000.0", "H": (np.eye(3) / 100.0).tolist()}]
    bad["prohibited_volumes"].append(far)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's sum of 3000th powers overflowed to inf
        res = _verify(tmp_path, bad)
        cert = certify(bad)
    assert res.exit_code in (0, 1) and "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    # the gauge itself, not inf: a 3000-norm lies within 3^(1/3000) above the max-norm
    tr = bad["trajectory"]
    d = np.column_stack([tr["xc"], tr["yc"], tr["zc"]]) - far["center"]
    top = float(np.abs(d / 100.0).max(axis=1).min())
    assert top <= cert["nodes"]["far"]["min_gauge"] <= top * 3 ** (1 / 3000) + 1e-12


# ---- with --scenario, the scenario's own limits and start, not the record's ----

HEMI = str(ROOT / "scenarios" / "hemisphere.yaml")


def _with_scenario(rec):
    return certify(rec, scenario=HEMI)


def test_the_scenario_limits_are_the_records_own_for_an_honest_plan(solved):
    from avoidopt.scenario import load_scenario
    from avoidopt.verify.envelope import scenario_limits

    _, _, rec = solved("hemisphere")
    mine, theirs = scenario_limits(load_scenario(HEMI)), rec["limits"]
    for key in ("x0", "u0", "u_rate_per_s"):
        assert np.allclose(mine[key], theirs[key], rtol=1e-12, atol=1e-15)
    for key in ("x_lb", "x_ub", "u_lb", "u_ub"):
        a = np.array(mine[key], dtype=float)
        b = np.array(theirs[key], dtype=float)
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True)
    assert _with_scenario(rec)["passed"]


@pytest.mark.parametrize("t0", [1e-9, 100.0])
def test_a_start_time_other_than_zero_is_not_the_scenarios_start(solved, t0):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["t0_s"] = t0
    bad["trajectory"]["yc"] = [y + 3000.0 for y in bad["trajectory"]["yc"]]
    bad["limits"]["x0"][1] += 3000.0
    cert = _with_scenario(bad)
    assert not cert["passed"] and not cert["scenario"]["initial_state_matches"]


@pytest.mark.parametrize("how", ["deleted", "widened"])
def test_a_60_degree_bank_fails_the_scenarios_bounds_whatever_the_record_says(solved, how):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["trajectory"]["mu"][20] = float(np.radians(60.0))
    if how == "deleted":
        del bad["limits"]
    else:
        bad["limits"]["u_ub"] = [[r[0], 1.6, 3.0] for r in bad["limits"]["u_ub"]]
        bad["limits"]["u_lb"] = [[r[0], -1.6, r[2]] for r in bad["limits"]["u_lb"]]
        bad["limits"]["u_rate_per_s"] = [1.0, 10.0, 10.0]
    cert = _with_scenario(bad)
    assert not cert["passed"] and not cert["limits"]["bounds"]["passed"]
    assert cert["limits"]["bounds"]["where"] == "input 20 mu high"
    if how == "widened":
        assert certify(bad)["limits"]["bounds"]["passed"]  # the record alone is fooled there


def test_a_jump_between_nodes_fails_the_dynamics_with_its_defect_bound_inflated(solved):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["trajectory"]["yc"][30] += 212.0
    bad["safety"]["defect_m"] = 1e6
    del bad["limits"]
    cert = _with_scenario(bad)
    assert not cert["passed"] and not cert["limits"]["dynamics"]["passed"]


def test_a_dive_below_ground_fails_the_scenarios_ground(solved):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["trajectory"]["zc"][25] = -338.0
    bad["limits"]["x_lb"] = [[r[0], r[1], None, *r[3:]] for r in bad["limits"]["x_lb"]]
    cert = _with_scenario(bad)
    assert not cert["passed"] and cert["limits"]["bounds"]["where"] == "node 25 zc low"


def test_a_bank_reversal_fails_the_rates_from_the_scenarios_own_input(solved):
    """75 deg/s at the first interval, with limits.u0 edited to make it look slow."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    bad["trajectory"]["mu"][0] = -bad["limits"]["u0"][1] * 2
    bad["limits"]["u0"][1] = bad["trajectory"]["mu"][0]
    cert = _with_scenario(bad)
    assert not cert["passed"] and cert["limits"]["rates"]["where"] == "input 0 mu"


# ---- depth as a distance, the whole ray (issue 34, item 3) ----

def _point_mass(rec):
    bad = copy.deepcopy(rec)
    bad["safety"]["margin_m"] = 0.0  # the paper's point mass: only the inside fails
    return bad


def test_a_plan_9_m_deep_inside_a_long_thin_box_fails_by_9_m(solved):
    """The constraint excess over a Lipschitz constant said 0.009 m, inside the 1 cm
    tolerance; the depth is now a distance."""
    _, _, rec = solved("hemisphere")
    bad = _point_mass(rec)
    tr = bad["trajectory"]
    mid = [float(np.mean(tr[a])) for a in ("xc", "yc", "zc")]
    k = len(tr["t"]) // 2
    # a 20 m wide, 20 km long box along the path's middle chord, its axis 9 m off the nodes
    d = np.array([tr[a][k + 1] - tr[a][k] for a in ("xc", "yc", "zc")])
    along = d / np.linalg.norm(d)
    side = np.cross(along, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, along)
    centre = np.array([tr[a][k] for a in ("xc", "yc", "zc")]) + 1.0 * side
    R = np.vstack([along / 10000.0, side / 10.0, up / 10.0])
    bad["prohibited_volumes"].append({"name": "slab", "kind": "box", "center": centre.tolist(),
                                      "velocity": [0.0, 0.0, 0.0],
                                      "atoms": [{"norm": "inf", "H": R.tolist()}]})
    del mid
    cert = certify(bad)
    slab = cert["clearance"]["pvs"]["slab"]
    assert not cert["passed"] and not slab["passed"]
    assert slab["min_m"] <= -8.9  # 9 m deep (the nodes 1 m off the axis of a 10 m half-width)


def test_a_terminal_ray_through_a_ball_16_km_ahead_fails(solved):
    _, _, rec = solved("hemisphere")
    bad = _point_mass(rec)
    tr = bad["trajectory"]
    pN = np.array([tr[a][-1] for a in ("xc", "yc", "zc")])
    g, c = tr["gamma"][-1], tr["chi"][-1]
    v = np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    bad["prohibited_volumes"].append({"name": "far", "kind": "ball",
                                      "center": (pN + 16000.0 * v).tolist(),
                                      "velocity": [0.0, 0.0, 0.0],
                                      "atoms": [{"norm": "2", "H": (np.eye(3) / 500.0).tolist()}]})
    cert = certify(bad)
    assert not cert["passed"] and not cert["terminal_ray"]["far"]["passed"]
    far = cert["clearance"]["pvs"]["far"]
    assert not far["passed"] and far["where"] == "terminal ray" and far["min_m"] <= -499.0
    # 1,600 km ahead: the ray is followed past any horizon
    bad["prohibited_volumes"][-1]["center"] = (pN + 1.6e6 * v).tolist()
    assert not certify(bad)["terminal_ray"]["far"]["passed"]


def test_a_recorded_radius_is_for_figures_only(solved):
    """Records carry each PV's bounding radius for the figures (issue 50, item 5); the
    verifier bounds each PV from its atoms, so a doctored radius changes no verdict."""
    problem, _, rec = solved("hemisphere")
    dome = next(pv for pv in rec["prohibited_volumes"] if pv["name"] == "dome")
    assert dome["radius_m"] == pytest.approx(problem.scene.pvs[0].radius_m)
    bad = copy.deepcopy(rec)
    k = 25
    centre = next(pv for pv in bad["prohibited_volumes"] if pv["name"] == "dome")["center"]
    for axis, value in zip(("xc", "yc", "zc"), np.asarray(centre) + [0, 0, 120.0],
                           strict=True):
        bad["trajectory"][axis][k] = float(value)  # a node inside the dome
    for pv in bad["prohibited_volumes"]:
        pv["radius_m"] = 1e-3  # "far from everything"
    cert = certify(bad)
    assert not cert["passed"] and cert["clearance"]["pvs"]["dome"]["min_m"] < 0
