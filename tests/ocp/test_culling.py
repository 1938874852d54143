import numpy as np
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
