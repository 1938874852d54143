import numpy as np
import pytest
import yaml

import avoidopt
from avoidopt.ocp.culling import cull, reach_radius_m
from avoidopt.scenario import validate_scenario
from avoidopt.scenario.generate import city_grid
from avoidopt.shapes import Cylinder, NormBall
from avoidopt.verify import check_record
from tests.conftest import ROOT

BASE = yaml.safe_load((ROOT / "scenarios" / "hemisphere.yaml").read_text())


def _scene(extra, **changes):
    data = {**BASE, **changes, "prohibited_volumes": BASE["prohibited_volumes"] + extra}
    return validate_scenario(data, "generated.yaml")


def test_cull_is_conservative():
    rng = np.random.default_rng(3)
    p0 = np.zeros(3)
    pvs = tuple(NormBall(rng.uniform(-6000, 6000, 3), np.full(3, 200.0)).canonical(f"b{i}")
                for i in range(300))
    pvs += (Cylinder(np.array([4000.0, 0.0]), 150.0).canonical("far-mast"),
            Cylinder(np.array([3000.0, 0.0]), 150.0).canonical("near-mast"))
    c = cull(pvs, p0, 3000.0, 20.0)
    kept = {pv.name for pv in c.kept}
    assert "near-mast" in kept and "far-mast" not in kept
    for pv in pvs:
        truly_reachable = np.linalg.norm(pv.center) - 200.0 <= 3000.0
        if pv.kind == "norm_ball" and truly_reachable:
            assert pv.name in kept
    assert all(bound > 3000.0 for _, bound in c.dropped)


def test_reach_radius():
    assert reach_radius_m(180.0, 20.0) == 1.05 * 3600.0


def test_city_scene_solves_like_its_reachable_part():
    city = city_grid(40, 40, spacing_m=400.0, origin_m=(3900.0, -8000.0))
    full = avoidopt.compile(_scene(city))
    kept = [pv.name for pv in full.data.pvs]
    assert 1 < len(kept) < 20 and len(full.culling.dropped) == 1601 - len(kept)
    small = avoidopt.compile(_scene([e for e in city if e["name"] in kept]))
    a, b = full.solve(), small.solve()
    assert a.status == b.status == "optimal"
    assert a.objective == b.objective and a.iterations == b.iterations


def test_terminal_ray_brings_back_a_far_pv(tmp_path):
    from avoidopt.records import build_record

    first = avoidopt.compile("hemisphere").solve()
    # an infinite-height mast far beyond reach, straight on the first solution's ray
    p, x = first.x[-1, :3], first.x[-1]
    v = np.array([np.cos(x[4]), np.sin(x[4])])
    axis = p[:2] + 9000.0 * v
    mast = {"name": "far-mast", "kind": "cylinder", "center_xy_m": axis.tolist(),
            "radius_m": 300.0}
    problem = avoidopt.compile(_scene([mast]))
    assert "far-mast" not in problem.model_pv_names
    sol = problem.solve()
    assert sol.status == "optimal"
    assert sol.culling.added == ("far-mast",)
    assert "far-mast" in problem.model_pv_names
    cert = check_record(build_record(sol))
    assert cert["passed"] and "far-mast" in cert["terminal_ray"]


def test_moving_start_rebuilds_when_a_pv_comes_into_reach():
    far = {"name": "far-ball", "kind": "ball", "center_m": [0.0, 6000.0, 100.0],
           "radius_m": 100.0}
    problem = avoidopt.compile(_scene([far]))
    assert "far-ball" not in problem.model_pv_names
    x0 = problem.x0.copy()
    x0[1] = 2500.0  # 3.5 km from the ball: now within reach
    problem.set_state(x0)
    assert "far-ball" in problem.model_pv_names


def test_culling_off_keeps_everything():
    far = {"name": "far-ball", "kind": "ball", "center_m": [0.0, 60000.0, 100.0],
           "radius_m": 100.0}
    problem = avoidopt.compile(_scene([far], culling={"enabled": False}))
    assert "far-ball" in problem.model_pv_names


def test_no_near_pv_is_missed_in_scenes_nobody_designed():
    """Random scenes of 40 PVs (balls of every norm, boxes, finite and infinite cylinders,
    a third moving) and random straight plans: every PV that a densely sampled node, chord
    or terminal-ray point comes within the clearance of is reported by ``near_misses``
    (its cheap all-PV prefilter included)."""
    from dataclasses import replace

    from avoidopt.ocp.culling import near_misses
    from avoidopt.shapes import Box, rotation

    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(40):
        pvs = []
        for k in range(40):
            c = rng.uniform([-3000, -3000, 0], [6000, 3000, 800])
            kind = k % 4
            size = rng.uniform(50, 400, 3)
            if kind == 0:
                p = float(rng.choice([1.0, 2.0, 3.0, np.inf]))
                shape = NormBall(c, size, p, rotation(*rng.uniform(-1, 1, 3)))
            elif kind == 1:
                shape = Box(c, size, rotation(rng.uniform(-1, 1)))
            elif kind == 2:
                shape = Cylinder(c[:2], size[0])
            else:
                shape = Cylinder(c[:2], size[0], 0.0, size[1] + 100.0)
            pv = shape.canonical(f"p{k}")
            if rng.random() < 0.3:
                pv = replace(pv, velocity=rng.uniform(-100, 100, 3))
            pvs.append(pv)
        t = np.linspace(0.0, 20.0, 51)
        chi, gam, V = rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1), rng.uniform(100, 200)
        x = np.zeros((51, 6))
        x[:, 0] = V * t * np.cos(chi)
        x[:, 1] = V * t * np.sin(chi) + rng.uniform(-500, 500)
        x[:, 2] = 300 + V * t * np.sin(gam)
        x[:, 3:] = gam, chi, V
        clearance = 25.0
        hits = set(near_misses(tuple((pv, 0.0) for pv in pvs), x, t, clearance))
        lam = np.linspace(0.0, 1.0, 21)
        ts = (t[:-1, None] + lam * np.diff(t)[:, None]).ravel()
        ps = (x[:-1, None, :3] + lam[:, None] * np.diff(x[:, :3], axis=0)[:, None]).reshape(-1, 3)
        v_N = V * np.array([np.cos(gam) * np.cos(chi), np.cos(gam) * np.sin(chi), np.sin(gam)])
        for pv in pvs:
            # chord samples at their own times; the ray in the PV's frame, out to 100 km
            near = np.any(pv.distance_lower_bound_m(ps - ts[:, None] * pv.velocity) <= clearance)
            s = np.geomspace(1.0, 1e5, 400)
            ray = x[-1, :3] + s[:, None] * (v_N - pv.velocity)
            near |= np.any(pv.distance_lower_bound_m(ray, t[-1]) <= clearance)
            if near:
                checked += 1
                assert pv.name in hits, pv.name
    assert checked >= 40  # the scenes do come near PVs (53 of 1600 here)


def test_the_convex_floor_never_lies_above_the_minimum():
    """``_convex_floor`` from four values of a convex function: at most its least value
    over the bracket (checked on a 2,001-point grid), for 2,000 random convex functions (a
    quadratic plus a kink) and brackets."""
    from avoidopt.ocp.culling import _convex_floor

    rng = np.random.default_rng(3)
    n = 2000
    q, c, k, m, off = (rng.uniform(0, 5, n), rng.uniform(-1, 2, n), rng.uniform(0, 3, n),
                       rng.uniform(-1, 2, n), rng.uniform(-1, 1, n))

    def f(x):
        return q * (x - c) ** 2 + k * np.abs(x - m) + off

    pts = np.sort(rng.uniform(-1, 2, (4, n)), axis=0)
    lo, x1, x2, hi = pts
    floor = _convex_floor(lo, x1, x2, hi, f(lo), f(x1), f(x2), f(hi))
    grid = lo + np.linspace(0, 1, 2001)[:, None] * (hi - lo)
    least = f(grid).min(axis=0)
    assert np.all(floor <= least + 1e-12)
    # and not vacuous: on brackets 1 cm wide (the search's, late on) within 5 cm of it
    lo, x1, x2, hi = lo + 0.01 * (pts - lo) / (hi - lo)
    floor = _convex_floor(lo, x1, x2, hi, f(lo), f(x1), f(x2), f(hi))
    least = f(lo + np.linspace(0, 1, 2001)[:, None] * (hi - lo)).min(axis=0)
    assert np.all(floor <= least + 1e-12) and np.all(floor >= least - 0.05)


def test_segments_reach_decides_as_the_least_gauge_does():
    """``_segments_reach`` (the early-ending search behind ``near_misses``) says yes exactly
    when the least gauge along some segment is at most the threshold: thresholds just
    below and just above the least gauge found independently (a 2,001-point grid refined
    by scipy), for balls of every norm, boxes, cylinders and a sliver polytope."""
    from scipy.optimize import minimize_scalar

    from avoidopt.ocp.culling import _segments_reach
    from avoidopt.shapes import Box, Polytope, rotation

    rng = np.random.default_rng(5)
    shapes = [NormBall(np.zeros(3), [200, 120, 60], p, rotation(0.3, 0.2, 0.1))
              for p in (1.0, 2.0, 3.5, np.inf)]
    shapes += [Box(np.zeros(3), [2, 400, 60], rotation(0.7)), Cylinder([0, 0], 80, 0, 40),
               Polytope.from_vertices(np.array([[-100, -80, 0], [150, -60, 0], [20, 140, 0],
                                                [0, 0, 3.0], [-60, 40, 1.0]]))]
    decided = 0
    for n, shape in enumerate(shapes):
        pv = shape.canonical(f"s{n}")
        for _ in range(12):
            a = rng.normal(scale=400, size=(3, 3))
            b = a + rng.normal(scale=300, size=(3, 3))

            grid = np.linspace(0, 1, 2001)
            least = np.inf
            for k in range(3):
                def along(t, k=k, a=a, b=b, pv=pv):
                    return pv.gauge(pv.center + a[k] + np.atleast_1d(t)[:, None] * (b[k] - a[k]))

                line = along(grid)
                j = int(line.argmin())
                best = minimize_scalar(lambda t, along=along: float(along(t)[0]),
                                       bounds=(grid[max(j - 1, 0)], grid[min(j + 1, 2000)]),
                                       method="bounded", options={"xatol": 1e-12})
                least = min(least, float(line.min()), float(best.fun))
            assert _segments_reach(pv, a, b, least * (1 + 1e-6) + 1e-9)
            assert not _segments_reach(pv, a, b, least * (1 - 1e-6) - 1e-9)
            decided += 1
    assert decided == 12 * len(shapes)


def _building(name, x, y, roof, width=2.0):
    box = {"name": name, "kind": "box", "center_m": [x, y, roof / 2],
           "size_m": [width, 40.0, roof]}
    return box


def test_buildings_below_the_floor_stay_out_and_the_plan_is_checked_against_them():
    """Floor 60 m, clearance about 24 m: a 30 m roof is out, a 40 m roof in (issue 32)."""
    sc = _scene([_building("low", 1500.0, 0.0, 30.0), _building("tall", 1800.0, 0.0, 40.0)],
                initial_state={**BASE["initial_state"], "zc_m": 100.0},
                bounds={"z_min_m": 60.0})
    problem = avoidopt.compile(sc)
    ceiling = 60.0 - problem.tightening.clearance_m
    assert 30.0 < ceiling < 40.0
    assert {pv.name for pv in problem.culling.kept} == {"dome", "tall"}
    assert [pv.name for pv, _ in problem.culling.dropped] == ["low"]
    sol = problem.solve()
    assert sol.status == "optimal" and sol.x[:, 2].min() >= 60.0 - 1e-6
    assert check_record(avoidopt.records.build_record(sol))["passed"]


def test_no_floor_when_the_terminal_ray_may_descend():
    sc = _scene([_building("low", 1500.0, 0.0, 30.0)],
                initial_state={**BASE["initial_state"], "zc_m": 100.0},
                bounds={"z_min_m": 60.0, "terminal_gamma_min_deg": -3.0})
    assert "low" in {pv.name for pv in avoidopt.compile(sc).culling.kept}


def test_a_plan_that_dips_toward_a_dropped_building_puts_it_back():
    """The a-posteriori check: the vertical gap counts only below the plan's lowest node."""
    from avoidopt.ocp.culling import near_misses
    from avoidopt.shapes import Box

    low = Box(np.array([1500.0, 0.0, 15.0]), np.array([2.0, 40.0, 30.0])).canonical("low")
    x = np.zeros((51, 6))
    x[:, 0] = np.linspace(0, 2600, 51)
    x[:, 2] = 100.0
    x[:, 5] = 130.0
    t = np.linspace(0, 20, 51)
    assert near_misses(((low, 70.0),), x, t, 24.0) == []
    x[29, 2] = 50.0  # a node 20 m above the roof, at x = 1508 m
    assert near_misses(((low, 70.0),), x, t, 24.0) == ["low"]
    x[29, 2] = 100.0
    x[:, 0] -= 2000.0  # the plan ends 900 m short of the building, level: clear
    assert near_misses(((low, 70.0),), x, t, 24.0) == []
    x[-1, 3] = -0.08  # its terminal ray descends through the building
    assert near_misses(((low, 70.0),), x, t, 24.0) == ["low"]


def test_a_moved_pv_keeps_its_highest_point_with_it():
    """move_pv / set_pv translate a PV: its top must follow, or a building raised into the
    plan's path would stay below the floor for the cull and the after-solve check."""
    from dataclasses import replace

    from avoidopt.shapes import Box, Polytope

    for pv in (Box(np.array([0.0, 0.0, 15.0]), np.array([2.0, 40.0, 30.0])).canonical("b"),
               Polytope.extruded(np.array([[0, 0], [20, 0], [0, 20.0]]), 0.0, 30.0)
               .canonical("p")):
        assert pv.highest_m == pytest.approx(30.0)
        up = replace(pv, center=pv.center + np.array([0.0, 0.0, 100.0]))
        assert up.highest_m == pytest.approx(130.0)
        assert cull((up,), np.zeros(3), 1e4, 20.0, ceiling_m=40.0).kept == (up,)
