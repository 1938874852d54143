"""Episodes verified like results: timing, dynamics, the path between samples, the start,
the clearance (issue 34, item 4). Honest episodes pass; doctored ones fail, each by name."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from avoidopt.verify import check_episode
from tests.conftest import ROOT

TRAP = str(ROOT / "scenarios" / "four-cylinders-trap.yaml")


@pytest.fixture(scope="module")
def episode():
    import avoidopt
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario

    sc = load_scenario("four-cylinders-trap")
    return build_episode_record(avoidopt.simulate(avoidopt.compile(sc)))


def test_the_honest_episode_passes_with_and_without_its_scenario(episode):
    for cert in (check_episode(episode), check_episode(episode, scenario=TRAP)):
        assert cert["passed"], cert
        assert cert["timing"]["passed"] and cert["dynamics"]["max_mismatch_m"] < 0.02
        assert cert["clearance"]["achieved_m"] >= cert["clearance"]["margin_m"] > 20.0


def _straight_through(ep, pv_name, delete_inside):
    """The flown path rewritten as a straight, steady line through ``pv_name``'s centre."""
    bad = copy.deepcopy(ep)
    f = bad["flown"]
    t = np.asarray(f["t"])
    pv = next(p for p in bad["prohibited_volumes"] if p["name"] == pv_name)
    x0, V = np.array([f["xc"][0], f["yc"][0], f["zc"][0]]), f["V"][0]
    target = np.array([pv["center"][0], pv["center"][1], x0[2]])
    heading = np.arctan2(*(target - x0)[[1, 0]])
    p = x0 + np.outer(V * t, [np.cos(heading), np.sin(heading), 0.0])
    f["xc"], f["yc"], f["zc"] = p[:, 0].tolist(), p[:, 1].tolist(), p[:, 2].tolist()
    f["gamma"], f["chi"] = [0.0] * len(t), [float(heading)] * len(t)
    if delete_inside:
        from tests.conftest import independent_gauge

        keep = independent_gauge(pv, p, t) >= 1.0
        for k, v in list(f.items()):
            if isinstance(v, list) and len(v) == len(t):
                f[k] = [x for x, ok in zip(v, keep, strict=True) if ok]
        bad["min_gauge_per_pv"] = {}
    return bad


def test_straight_through_a_cylinder_with_the_samples_inside_deleted_fails(episode):
    bad = _straight_through(episode, "ahead", delete_inside=True)
    for cert in (check_episode(bad), check_episode(bad, scenario=TRAP)):
        assert not cert["passed"]
        assert all(v["passed"] for v in cert["flown"].values())  # no sample is inside
        assert not cert["timing"]["passed"] and cert["timing"]["largest_gap_s"] > 1.0
        assert not cert["clearance"]["pvs"]["ahead"]["passed"]
        assert cert["clearance"]["pvs"]["ahead"]["min_m"] < -10.0  # the gap's chord: inside


def test_a_sample_moved_212_m_fails_the_dynamics(episode):
    bad = copy.deepcopy(episode)
    k = len(bad["flown"]["t"]) // 2
    bad["flown"]["yc"][k] += 212.0
    cert = check_episode(bad)
    assert not cert["passed"] and not cert["dynamics"]["passed"]
    # the flight into it, or out of it (both 212 m off)
    assert cert["dynamics"]["where"].split(",")[0] in (f"sample {k - 1}", f"sample {k}")
    assert cert["dynamics"]["max_mismatch_m"] > 200.0


def test_a_steady_flight_at_the_wrong_speed_fails_the_dynamics(episode):
    """Positions consistent with each other, but not with the recorded airspeed."""
    bad = copy.deepcopy(episode)
    bad["flown"]["V"] = [v * 1.2 for v in bad["flown"]["V"]]
    assert not check_episode(bad)["dynamics"]["passed"]


def test_a_truncated_episode_and_a_late_start_fail_the_timing(episode):
    bad = copy.deepcopy(episode)
    n = len(bad["flown"]["t"]) // 2
    for k, v in list(bad["flown"].items()):
        if isinstance(v, list) and len(v) == len(episode["flown"]["t"]):
            bad["flown"][k] = v[:n]
    assert not check_episode(bad)["timing"]["passed"]
    late = copy.deepcopy(episode)
    late["flown"]["t"] = [t + 1.0 for t in late["flown"]["t"]]
    assert not check_episode(late)["timing"]["passed"]


def test_a_start_moved_3_km_fails_against_the_scenario(episode):
    bad = copy.deepcopy(episode)
    bad["flown"]["yc"] = [y + 3000.0 for y in bad["flown"]["yc"]]
    assert check_episode(bad)["passed"]  # consistent in itself, and far from every PV
    cert = check_episode(bad, scenario=TRAP)
    assert not cert["passed"] and not cert["start"]["passed"]


@pytest.mark.parametrize("margin", [None, -5.0], ids=["missing", "negative"])
def test_an_episode_without_a_margin_fails_on_its_own(episode, margin):
    bad = copy.deepcopy(episode)
    if margin is None:
        del bad["safety"]
    else:
        bad["safety"]["margin_m"] = margin
    cert = check_episode(bad)
    assert not cert["passed"] and cert["clearance"]["margin_m"] is None
    assert check_episode(bad, scenario=TRAP)["passed"]  # the scenario says it


def test_a_namesake_pv_fails_an_episode(episode):
    bad = copy.deepcopy(episode)
    bad["prohibited_volumes"].append(copy.deepcopy(bad["prohibited_volumes"][0]))
    cert = check_episode(bad)
    assert not cert["passed"] and cert["duplicate_pv_names"] == [bad["prohibited_volumes"][0]
                                                                 ["name"]]


def test_an_episode_that_says_it_summarises_pvs_fails(episode):
    """Episodes list every PV: one with a summary and a PV left out passed alone (review)."""
    bad = copy.deepcopy(episode)
    bad["prohibited_volumes"] = bad["prohibited_volumes"][1:]
    bad["pv_summary"] = {"count": 1, "names_sha256": "", "near_m": 100.0}
    for cert in (check_episode(bad), check_episode(bad, scenario=TRAP)):
        assert not cert["passed"] and not cert["summary"]["passed"]


def test_the_honest_episode_keeps_its_limits(episode):
    """Inputs within their bounds, changes within their rates, above the ground."""
    cert = check_episode(episode)
    assert cert["limits"]["checked"] and cert["limits"]["passed"], cert["limits"]
    assert check_episode(episode, scenario=TRAP)["limits"]["passed"]


def test_an_episode_flown_below_the_ground_fails(episode):
    """The whole flight moved 137 m under the ground (z = 0): the altitude check."""
    bad = copy.deepcopy(episode)
    f = bad["flown"]
    f["zc"] = [z - f["zc"][0] - 137.0 for z in f["zc"]]
    cert = check_episode(bad)
    assert not cert["passed"] and not cert["limits"]["altitude"]["passed"]
    assert "below the ground" in cert["limits"]["altitude"]["where"]


def test_a_70_degree_bank_at_throttle_2_5_fails(episode):
    """14 s at 70 deg bank and throttle 2.5, the path rewritten to match (flown by the
    verifier's own model, so that the dynamics agree): the bounds and rates say no."""
    from avoidopt.verify.continuous import aircraft_of
    from avoidopt.verify.eom import PointMass

    bad = copy.deepcopy(episode)
    f = bad["flown"]
    t = np.asarray(f["t"])
    model = PointMass(aircraft_of(bad))
    keys = ("xc", "yc", "zc", "gamma", "chi", "V")
    x = np.array([f[k][0] for k in keys])
    for k in range(1, len(t)):
        if 2.0 <= t[k - 1] < 16.0:
            f["mu"][k - 1], f["throttle"][k - 1] = np.radians(70.0), 2.5
        u = np.array([f["alpha"][k - 1], f["mu"][k - 1], f["throttle"][k - 1]])
        x = model.flow(x, u, t[k] - t[k - 1], 1, 8)[-1]
        for j, key in enumerate(keys):
            f[key][k] = float(x[j])
    cert = check_episode(bad)
    assert cert["dynamics"]["passed"]  # the doctored path is flyable ...
    lim = cert["limits"]  # ... but not within the scenario's limits
    assert not cert["passed"] and not lim["bounds"]["passed"] and not lim["rates"]["passed"]
    assert lim["bounds"]["max_violation"] == pytest.approx(1.5, abs=1e-5)  # 2.5 vs 1


def test_a_sideways_slide_in_a_tailwind_fails_the_dynamics(episode):
    """A 20 m/s tailwind in the tracking settings; every sample moved 1 m further to the
    side than the one before: the wind is integrated, not a 1 m allowance in any direction."""
    bad = copy.deepcopy(episode)
    bad["simulation"]["tracking"]["wind_mps"] = [20.0, 0.0, 0.0]
    f = bad["flown"]
    t = np.asarray(f["t"])
    f["xc"] = [x + 20.0 * ti for x, ti in zip(f["xc"], t, strict=True)]  # the wind's drift
    honest = check_episode(bad)
    assert honest["dynamics"]["passed"], honest["dynamics"]
    f["yc"] = [y + 1.0 * k for k, y in enumerate(f["yc"])]
    cert = check_episode(bad)
    assert not cert["passed"] and not cert["dynamics"]["passed"]
    assert 0.9 < cert["dynamics"]["max_mismatch_m"] < 1.1
