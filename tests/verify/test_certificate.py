import copy
import json

import numpy as np
import pytest

from avoidopt.verify import check_record, ray_min_gauge


def test_certificate_catches_a_node_inside(solved):
    _, _, rec = solved("hemisphere")
    assert rec["certificate"]["passed"]
    bad = copy.deepcopy(rec)
    pv = bad["prohibited_volumes"][0]
    bad["trajectory"]["xc"][10], bad["trajectory"]["yc"][10] = pv["center"][0], pv["center"][1]
    bad["trajectory"]["zc"][10] = 10.0
    cert = check_record(bad)
    assert not cert["passed"] and cert["nodes"][pv["name"]]["node"] == 10


def test_certificate_catches_a_ray_into_a_pv(solved):
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    tr = bad["trajectory"]
    pv = bad["prohibited_volumes"][0]
    # point the final heading at the dome's centre, level
    dx, dy = pv["center"][0] - tr["xc"][-1], pv["center"][1] - tr["yc"][-1]
    tr["chi"][-1] = float(np.arctan2(dy, dx))
    tr["gamma"][-1] = float(np.arctan2(-tr["zc"][-1] + 100.0, np.hypot(dx, dy)))
    assert not check_record(bad)["terminal_ray"][pv["name"]]["passed"]


def test_ray_min_gauge_moving_pv():
    pv = {"center": [1000.0, 0.0, 0.0], "velocity": [-50.0, 0.0, 0.0],
          "atoms": [{"norm": "2", "H": (np.eye(3) / 100).tolist()}]}
    # flying at it head-on: the relative speed closes the gap
    assert ray_min_gauge(pv, np.zeros(3), np.array([100.0, 0, 0])) < 1e-6
    # the PV runs away faster than we follow
    pv["velocity"] = [200.0, 0.0, 0.0]
    assert ray_min_gauge(pv, np.zeros(3), np.array([100.0, 0, 0])) == np.float64(10.0)


def test_between_nodes_sees_what_the_nodes_miss(solved):
    from avoidopt.verify import between_nodes

    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy(rec)
    tr = bad["trajectory"]
    k = 10
    mid = [(tr[a][k] + tr[a][k + 1]) / 2 for a in ("xc", "yc", "zc")]
    # a 10 m cube centred on the path halfway between nodes 10 and 11 (52 m apart)
    bad["prohibited_volumes"].append({
        "name": "pole", "kind": "box", "center": mid, "velocity": [0.0, 0.0, 0.0],
        "atoms": [{"norm": "inf", "H": (np.eye(3) / 5.0).tolist()}]})
    assert check_record(bad)["nodes"]["pole"]["passed"]
    bn = between_nodes(bad)
    assert not bn["pvs"]["pole"]["passed"] and bn["pvs"]["pole"]["interval"] == k
    assert bn["pvs"]["pole"]["min_gauge"] < 0.2
    assert bn["max_node_defect_m"] < 0.1  # RK2 at 0.4 s against a tight integration


@pytest.mark.parametrize("between_nodes", [True, False])
def test_between_nodes_safety_keeps_the_polyhedron_corner_out(between_nodes):
    """The chord constraints are what keeps the flown path out between the nodes."""
    import avoidopt
    from avoidopt.records import build_record
    from avoidopt.scenario import load_scenario, scenario_with

    # no clearance: the paper's point mass (with half a span the nodes alone keep it out)
    sc = scenario_with(load_scenario("polyhedron"),
                       {"safety": {"between_nodes": between_nodes, "margin_m": 0.0}})
    problem = avoidopt.compile(sc)
    rec = build_record(problem.solve())
    assert rec["status"] == "optimal" and rec["certificate"]["nodes"]["tower"]["passed"]
    bn = rec["certificate"]["between_nodes"]
    assert bn["enforced"] is between_nodes
    if between_nodes:
        assert bn["passed"] and rec["certificate"]["passed"]
        assert bn["pvs"]["tower"]["min_gauge"] >= 1.0
    else:  # the paper's node-only form cuts the tower's corner (0.934 when measured)
        assert bn["pvs"]["tower"]["min_gauge"] < 0.99 and not bn["passed"]


def test_margin_keeps_its_distance():
    """A user margin of 30 m: every node at least 30 m from the dome's surface."""
    import avoidopt
    from avoidopt.scenario import load_scenario, scenario_with

    sc = scenario_with(load_scenario("hemisphere"), {"safety": {"margin_m": 30.0}})
    sol = avoidopt.compile(sc).solve()
    assert sol.status == "optimal"
    center, radius = np.array([1500.0, 150.0, 0.0]), 250.0
    dist = np.linalg.norm(sol.x[:, :3] - center, axis=1) - radius
    above = sol.x[:, 2] >= 0.0
    assert dist[above].min() >= 30.0 - 1e-3


def test_limits_catch_a_broken_dynamics_bound_and_rate(solved):
    from avoidopt.verify import certify

    _, _, rec = solved("hemisphere")
    assert rec["certificate"]["limits"]["passed"]
    bad = copy.deepcopy(rec)
    bad["trajectory"]["V"][20] += 0.5  # a defect in the dynamics
    lim = certify(bad)["limits"]
    assert not lim["dynamics"]["passed"] and "interval 19 V" in lim["dynamics"]["where"]
    bad = copy.deepcopy(rec)
    bad["trajectory"]["mu"][7] = np.radians(25.0)  # above the 20 deg bound, and too fast
    lim = certify(bad)["limits"]
    assert not lim["bounds"]["passed"] and lim["bounds"]["where"] == "input 7 mu high"
    assert not lim["rates"]["passed"]
    bad = copy.deepcopy(rec)
    bad["limits"]["x0"][2] += 1.0
    assert not certify(bad)["limits"]["initial_state"]["passed"]


def test_verify_command(solved, tmp_path):
    import json

    from typer.testing import CliRunner

    from avoidopt.cli import app
    from avoidopt.records import write_json

    runner = CliRunner()
    _, _, rec = solved("hemisphere")
    good = tmp_path / "good.json"
    write_json(good, rec)
    res = runner.invoke(app, ["verify", str(good), "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["passed"]
    bad = copy.deepcopy(rec)
    bad["trajectory"]["zc"][25] = 10.0  # into the dome and off the dynamics
    write_json(tmp_path / "bad.json", bad)
    res = runner.invoke(app, ["verify", str(tmp_path / "bad.json")])
    assert res.exit_code == 1 and "FAILED" in res.output
    for text, msg in (("{", "not JSON"), ("[1, 2]", "not a result"), ('{"a": 1}', "not a")):
        (tmp_path / "x.json").write_text(text)
        res = runner.invoke(app, ["verify", str(tmp_path / "x.json")])
        assert res.exit_code == 2 and msg in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["verify", str(tmp_path / "missing.json")])
    assert res.exit_code == 2 and "cannot read" in res.output


def _ball_pv(name, center, radius, norm="2"):
    return {"name": name, "kind": "ball", "center": list(map(float, center)),
            "velocity": [0.0, 0.0, 0.0],
            "atoms": [{"norm": norm, "H": (np.eye(3) / radius).tolist()}]}


def test_a_pv_far_from_the_ray_gets_a_sound_bound_and_one_on_it_the_search(solved):
    from avoidopt.verify import certify

    _, _, rec = solved("hemisphere")
    tr = rec["trajectory"]
    p_N = np.array([tr[k][-1] for k in ("xc", "yc", "zc")])
    g, c, V = (tr[k][-1] for k in ("gamma", "chi", "V"))
    d = np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    side = np.cross(d, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    record = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    # 2 km off the ray's line, and 50 km down the ray right on it (the ray enters it)
    far = _ball_pv("far", p_N + 3000.0 * d + 2000.0 * side, 100.0)
    cube = _ball_pv("cube", p_N + 3000.0 * d - 2000.0 * side, 100.0, norm="inf")
    on = _ball_pv("on", p_N + 50_000.0 * d, 100.0)
    record["prohibited_volumes"] += [far, cube, on]
    cert = json.loads(json.dumps(certify(record)))  # as written: plain JSON types
    ray = cert["terminal_ray"]
    assert ray["far"]["exact"] is False and ray["far"]["passed"]
    searched = ray_min_gauge(far, p_N, V * d, t0_s=float(tr["t"][-1]))
    assert 2.0 <= ray["far"]["min_gauge"] <= searched  # a lower bound, and close
    assert searched - ray["far"]["min_gauge"] < 0.1 * searched
    cubed = ray_min_gauge(cube, p_N, V * d, t0_s=float(tr["t"][-1]))
    assert ray["cube"]["exact"] is False and 2.0 <= ray["cube"]["min_gauge"] <= cubed
    assert ray["on"]["exact"] is True and not ray["on"]["passed"]
    assert not cert["passed"]
    assert ray["dome"]["passed"]  # behind the ray: bounded too


def test_a_failed_conic_ray_program_is_no_verdict_the_closed_form_runs(solved, monkeypatch):
    """The terminal ray of hemisphere-cylinder passes the mast (the paper's Fig. 8). When
    the half-line's conic program fails, the ray is measured in closed form instead of
    falling back on the bounding ball (a bound is no verdict): the same distance to 3 mm,
    the record says which method was used, and the honest plan still passes."""
    import avoidopt.verify.certificate as certificate
    from avoidopt.verify import certify
    from avoidopt.verify.distance import Distances

    _, _, rec = solved("hemisphere-cylinder")
    record = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    conic = certify(record)["clearance"]["pvs"]
    real = certificate.distances

    def failing(region, a, e, half_line=False):
        if half_line:
            return Distances(np.full(len(np.atleast_2d(a)), np.nan), np.zeros(1), False)
        return real(region, a, e, half_line)

    monkeypatch.setattr(certificate, "distances", failing)
    cert = certify(record)
    pvs = cert["clearance"]["pvs"]
    measured = [n for n, v in pvs.items() if conic[n]["ray_method"] == "conic"]
    assert measured, "the ray comes near some PV"
    for name in measured:
        assert pvs[name]["ray_method"] == "closed form" and pvs[name]["exact"]
        assert pvs[name]["ray_m"] <= conic[name]["ray_m"] + 1e-4  # a lower bound ...
        assert pvs[name]["ray_m"] == pytest.approx(conic[name]["ray_m"], abs=3e-3)  # ... tight
    assert cert["clearance"]["passed"] and cert["passed"]


def test_a_terminal_ray_that_descends_reaches_the_ground_and_fails():
    """A plan ending in a descent (terminal_gamma_min_deg < 0) was certified: its "safe
    forever" ray met the ground 28 s after the horizon. The scenario is warned at load."""
    import avoidopt
    from avoidopt.records import build_record
    from avoidopt.scenario import load_scenario, scenario_with
    from avoidopt.verify import certify

    sc = scenario_with(load_scenario("hemisphere"), {
        "initial_state.gamma_deg": -3.0, "initial_state.zc_m": 300.0,
        "initial_input.mu_deg": 0.0, "bounds.terminal_gamma_min_deg": -3.0,
        "bounds.terminal_gamma_max_deg": 0.0,
        "prohibited_volumes.dome.center_m": [1500.0, 3000.0, 0.0]})
    assert any("terminal_gamma_min_deg: below 0" in str(w) for w in sc.warnings)
    sol = avoidopt.compile(sc).solve()
    assert sol.is_feasible and sol.x[-1, 3] < -0.01  # the model allows the descent
    cert = certify(build_record(sol))
    st = cert["steady"]
    assert not st["passed"] and not cert["passed"]
    x_N = sol.x[-1]
    assert st["reaches_ground_s"] == pytest.approx(x_N[2] / (-x_N[5] * np.sin(x_N[3])))
    level_record = build_record(avoidopt.compile("hemisphere").solve())
    level = certify(level_record)["steady"]
    assert level["passed"] and level["reaches_ground_s"] is None
    # doctored to hide it: every gamma 2 pi higher (sin and cos see no change), or flown
    # backwards, or level but under the ground
    rec = build_record(sol)
    wrapped = copy.deepcopy(rec)
    wrapped["trajectory"]["gamma"] = [g + 2 * np.pi for g in rec["trajectory"]["gamma"]]
    backwards = copy.deepcopy(level_record)
    backwards["trajectory"]["V"] = [-v for v in level_record["trajectory"]["V"]]
    backwards["trajectory"]["gamma"] = [0.05] * len(level_record["trajectory"]["gamma"])
    under = copy.deepcopy(level_record)
    under["trajectory"]["zc"] = [z - 1000.0 for z in level_record["trajectory"]["zc"]]
    for name, doctored in (("wrapped", wrapped), ("backwards", backwards), ("under", under)):
        assert not certify(doctored)["steady"]["passed"], name
