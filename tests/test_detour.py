"""The detour guess: the cheapest offset of the reference path that clears every PV."""

import numpy as np
import pytest
import yaml

import avoidopt
from avoidopt import detour
from avoidopt.guess import Detour
from avoidopt.records import build_record
from avoidopt.records.guess import as_guess
from avoidopt.scenario.loader import load_scenario
from avoidopt.verify import certify
from tests.conftest import ROOT

# a wall across the reference's path from 400 m to the right to 60 m to its left, above
# the 200 m ceiling: the way past is round its left end, level (climbing cannot clear it)
WALL = """name: wall
initial_state: {xc_m: 0, yc_m: 0, zc_m: 120, gamma_deg: 0, chi_deg: 0, V_mps: 130}
bounds: {z_min_m: 60, z_max_m: 200, terminal_z_min_m: 60}
prohibited_volumes:
  - {name: wall, kind: box, center_m: [1800, -170, 150], size_m: [40, 460, 300]}
"""


def _box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance (m) of points ``p`` (n, 3) outside an axis-aligned box, 0 inside."""
    return np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)


@pytest.fixture(scope="module")
def wall(tmp_path_factory):
    path = tmp_path_factory.mktemp("wall") / "wall.yaml"
    path.write_text(WALL)
    return path, avoidopt.compile(path)


def test_the_detour_goes_round_the_open_end_of_a_wall_and_clears_it(wall):
    """Its nodes and the chords between them keep the clearance from the wall, by the
    box's own distance (not the module's), and it passes left, not through the wall."""
    _, problem = wall
    x, u, u_f, name = detour.best_detour(problem)
    shape, dy, dz = name.split(":")
    assert float(dy) > 60.0  # left of the wall's end at y = +60 m
    lo, hi = np.array([1780.0, -400.0, 0.0]), np.array([1820.0, 60.0, 300.0])
    fine = np.concatenate([np.linspace(a, b, 20) for a, b in zip(x[:-1, :3], x[1:, :3],
                                                                 strict=True)])
    margin = float(problem.scene.margin_m)
    assert _box_distance(fine, lo, hi).min() >= margin + detour.PAD_M - 1e-6
    # states read off the path: it starts at x(t0), ends inside the altitude bounds
    assert np.allclose(x[0], problem.x0) and x.shape == (problem.scene.N + 1, 6)
    assert 60.0 + detour.BOUND_GUARD_M - 1e-9 <= x[-1, 2] <= 200.0 - detour.BOUND_GUARD_M + 1e-9
    assert u.shape == (problem.scene.N, 3) and np.array_equal(u_f, u[-1])


def test_the_detour_is_the_cheapest_candidate_that_clears(wall):
    """Checked cheapest first in batches: the same candidate as every one checked at once."""
    _, problem = wall
    d = problem.scene
    t = np.arange(d.N + 1) * d.dt_s
    names, p = detour.paths(problem.x_ref, t, 60.0, 200.0)
    margin = float(d.margin_m)
    clear = detour.clearances(detour.scene_index(problem), p, problem.t0_s + t,
                              float(problem.x_ref[-1, 5]), margin + detour.REACH_M) \
        >= margin + detour.PAD_M
    assert clear.any() and not clear.all()
    costs = [detour.cost(d, problem.x_ref, problem.u_ref,
                         *detour.flown_as(q, t, problem.x_ref, problem.u_ref, d.u_lb, d.u_ub))
             for q in p]
    cheapest = min(np.flatnonzero(clear), key=lambda c: costs[c])
    assert detour.best_detour(problem)[3] == names[cheapest]


def test_a_solve_from_the_detour_is_optimal_and_certified(wall):
    path, problem = wall
    sol = problem.solve(init="detour")
    assert sol.status == "optimal" and sol.init.split(":")[1] in detour.SHAPES
    assert certify(build_record(sol), scenario=str(path))["passed"]


def test_the_states_of_an_arc_bank_at_its_turn_rate():
    """A level circle of radius R at speed V: heading along the tangent, bank
    atan(V^2 / (g R)), flight-path angle 0."""
    V, R, dt = 130.0, 3000.0, 0.2
    t = np.arange(101) * dt
    th = V * t / R
    p = np.column_stack([R * np.sin(th), R * (1.0 - np.cos(th)), np.full_like(t, 100.0)])
    x_ref = np.column_stack([p, np.zeros_like(t), th, np.full_like(t, V)])
    u_ref = np.zeros((100, 3))
    x, u = detour.flown_as(p, t, x_ref, u_ref, np.array([-1.0, -1.0, 0.0]),
                           np.array([1.0, 1.0, 1.0]))
    assert np.allclose(x[:, 4], th, atol=1e-4) and np.allclose(x[:, 3], 0.0)
    bank = np.arctan(V**2 / (detour.isa.G0_MPS2 * R))
    assert np.allclose(u[:, 1], bank, rtol=1e-3)


@pytest.mark.parametrize("name", ["hostile-pilot", "urban"])
def test_shipped_scenarios_keep_their_minimum_from_the_detour(name):
    """Where the reference clears (hostile-pilot) the detour is the reference; urban's
    detour goes round its towers to the same minimum, certified."""
    path = ROOT / "scenarios" / f"{name}.yaml"
    problem = avoidopt.compile(load_scenario(path))
    ref = problem.solve(init="reference")
    sol = problem.solve(init="detour")
    assert sol.status == ref.status == "optimal"
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    if name == "hostile-pilot":
        assert sol.init == "detour:reference" and sol.iterations == ref.iterations
    else:
        assert sol.init.startswith("detour:") and sol.init != "detour:reference"
        assert certify(build_record(sol), scenario=str(path))["passed"]


def test_detour_is_a_named_guess(tmp_path):
    assert as_guess("detour") == Detour()
    path = tmp_path / "wall.yaml"
    path.write_text(WALL + "init: detour\n")
    assert load_scenario(path).init == "detour"
    shipped = yaml.safe_load((ROOT / "scenarios" / "manhattan-midtown.yaml").read_text())
    assert shipped["init"] == "detour"
