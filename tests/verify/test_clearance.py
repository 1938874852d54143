"""The fast signed distances: against the conic programs, the index against brute force."""

import json
from itertools import combinations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from avoidopt.verify.clearance import Clearance, Segments
from avoidopt.verify.distance import distances
from avoidopt.verify.parts import HalfPart, NormPart
from avoidopt.verify.regions import Region, from_record, from_scenario, prism
from tests.conftest import ROOT


def _shipped_regions():
    regions = []
    for name in ("urban", "city-block", "hemisphere", "hemisphere-cylinder", "polyhedron"):
        regions += from_scenario(str(ROOT / "scenarios" / f"{name}.yaml"))[0]
    # extreme aspect ratios: a 1 m x 2 km wall turned 37 deg, a needle, a thin sliver
    regions.append(prism("wall", np.array([[0, 0], [2000, 0], [2000, 1], [0, 1]]) @ np.array(
        [[np.cos(0.65), np.sin(0.65)], [-np.sin(0.65), np.cos(0.65)]]), 0.0, 300.0))
    regions.append(prism("needle", np.array([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]),
                         10.0, 900.0))
    regions.append(prism("sliver", np.array([[0, 0], [500, 2], [1000, 0]]), 0.0, 40.0))
    return regions


def test_closed_forms_are_the_conic_distance_and_never_above_it():
    """Outside: within 3 mm of Clarabel's distance and never more than 0.1 mm above it
    (a lower bound); inside: zero or less, as the conic program says. Lower-bound kinds
    never exceed it."""
    regions = _shipped_regions()
    C = Clearance(regions)
    assert {"prism", "disc", "cap", "bound"} <= set(C.kind)
    rng = np.random.default_rng(7)
    for k, r in enumerate(regions):
        scale = min(r.radius_m, 2000.0) if np.isfinite(r.radius_m) else 300.0
        a = r.ref + rng.normal(0, 1.2 * scale, (24, 3))
        b = a + rng.normal(0, 0.4 * scale, (24, 3))
        mine = C.segment_min(np.full(24, k), a, b, np.zeros(24), np.zeros(24))
        conic = distances(r, a - r.ref, b - a)
        assert conic.solved
        out = conic.distance_m > 1e-3
        assert np.all(mine[out] <= conic.distance_m[out] + 1e-4), r.name
        assert np.all(mine[~out] <= 1e-3), r.name
        if C.kind[k] != "bound":
            assert np.all(mine[out] >= conic.distance_m[out] - 3e-3), r.name


def test_a_hemisphere_is_its_closed_form_at_chosen_points():
    """A 250 m dome on the ground: beside it, above it, under the ground, inside it."""
    dome = Region("dome", np.zeros(3), (NormPart(2.0, np.eye(3) / 250.0),
                                        HalfPart(np.array([[0.0, 0.0, -1.0]]), np.zeros(1))),
                  radius_m=250.0)
    C = Clearance([dome])
    assert C.kind[0] == "cap"
    p = np.array([[400.0, 0, 0], [0, 0, 300.0], [100.0, 0, -30.0], [300.0, 0, -40.0],
                  [0, 0, 100.0], [0, 0, 5.0]])
    got = C.signed(np.zeros(len(p), int), p, np.zeros(len(p)))
    assert got == pytest.approx([150.0, 50.0, 30.0, np.hypot(50.0, 40.0), -100.0, -5.0])


def test_the_index_misses_no_region_of_a_dense_field():
    """Nearest by the index equals the least over every region, on 3,000 boxes of a field
    (rotated, 5-150 m tall) and paths low through it."""
    rng = np.random.default_rng(3)
    regions, boxes = [], []
    for i in range(3000):
        c = rng.uniform(-3000, 3000, 2)
        w, d = rng.uniform(8, 60, 2)
        ang = rng.uniform(0, np.pi)
        R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        xy = c + np.array([[-w, -d], [w, -d], [w, d], [-w, d]]) / 2 @ R.T
        top = float(rng.uniform(5, 150))
        regions.append(prism(f"b{i}", xy, 0.0, top))
        boxes.append([*xy.min(axis=0), 0.0, *xy.max(axis=0), top])
    C = Clearance(regions)
    p = np.cumsum(rng.normal(0, 40, (120, 3)), axis=0) + [-2000.0, 0.0, 80.0]
    seg = Segments.path(p, np.arange(len(p)) * 0.4)
    near = C.nearest(seg, 50.0)
    n = len(seg)
    # a box whose corners lie 50 m or more from the path's box on some axis is 50 m or
    # more from every segment: the brute force skips only those (all but 66 here)
    boxes = np.array(boxes)
    gap = np.maximum(boxes[:, :3] - p.max(axis=0), p.min(axis=0) - boxes[:, 3:]).max(axis=1)
    assert 0 < np.count_nonzero(gap < 50.0) < len(regions)
    every = np.full(n, np.inf)
    for k in np.flatnonzero(gap < 50.0):
        v = C.segment_min(np.full(n, k), seg.a, seg.b, seg.t_a, seg.t_b)
        every = np.minimum(every, v)
    within = every < 50.0
    assert within.any() and (~within).any()
    assert near.distance_m[within] == pytest.approx(every[within], abs=1e-9)
    assert np.all(~np.isfinite(near.distance_m[~within]) | (near.distance_m[~within] >= 50.0))


def test_the_ray_reaches_a_box_far_down_it_and_passes_one_beside_it():
    """A level ray at 100 m meets a 150 m tower 40 km ahead (nothing nearer), and keeps
    the distance from one 80 m to its side."""
    ahead = prism("ahead", np.array([[40000, -20], [40040, -20], [40040, 20], [40000, 20]]),
                  0.0, 150.0)
    beside = prism("beside", np.array([[5000, 80], [5040, 80], [5040, 120], [5000, 120]]),
                   0.0, 150.0)
    C = Clearance([ahead, beside])
    seg = C.ray_segments(np.array([0.0, 0.0, 100.0]), np.array([130.0, 0.0, 0.0]), 0.0, 30.0)
    near = C.nearest(seg, 30.0)
    assert near.distance_m.min() < 0.0 and C.names[near.region[np.argmin(near.distance_m)]] \
        == "ahead"
    seg = C.ray_segments(np.array([0.0, 0.0, 100.0]), np.array([130.0, 0.0, 0.0]), 0.0, 100.0)
    rows = dict((C.names[r], d) for r, d, _, _ in C.per_region(seg, 100.0))
    assert rows["beside"] == pytest.approx(80.0, abs=1e-3)


def test_a_moving_region_is_met_where_it_is_at_the_segment_time():
    """A ball flying at 100 m/s along x meets a point waiting at x = 1 km after 10 s."""
    ball = Region("intruder", np.zeros(3), (NormPart(2.0, np.eye(3) / 50.0),),
                  velocity=np.array([100.0, 0.0, 0.0]), radius_m=50.0)
    C = Clearance([ball])
    p = np.array([[1000.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    seg = Segments(p[:1], p[1:], np.array([0.0]), np.array([20.0]))
    near = C.nearest(seg, 10.0)
    assert -50.0 - 0.01 <= near.distance_m[0] <= -50.0
    seg = Segments(p[:1], p[1:], np.array([0.0]), np.array([5.0]))
    assert C.nearest(seg, 1000.0).distance_m[0] == pytest.approx(450.0, abs=1e-3)


def _vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every feasible intersection of three of the planes ``A d = b`` (brute force)."""
    out = []
    for i, j, k in combinations(range(len(b)), 3):
        M = A[[i, j, k]]
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        v = np.linalg.solve(M, b[[i, j, k]])
        if np.all(A @ v <= b + 1e-6):
            out.append(v)
    return np.array(out)


def test_a_thin_terrain_tile_keeps_a_bounding_radius():
    """The shipped ridge's tile at the raster's east edge (150 m x 1.5 km, 49 rows) defeats
    Qhull's halfspace intersection; its radius was inf, so every escape's terminal ray was
    followed for 1,000 km (10,000 pieces) and the backstop took 1.1 s a cycle. Now the
    corner of its bounding box: finite and beyond every vertex."""
    rec = json.loads((ROOT / "tests" / "data" / "thin_tile.json").read_text())["record"]
    r = from_record(rec)
    A, b = r.parts[0].A, r.parts[0].b
    far = np.linalg.norm(_vertices(A, b), axis=1).max()
    assert far <= r.radius_m < 1.05 * far
    C = Clearance([r])
    assert C._always.size == 0  # indexed by its box, not met by every segment
    seg = C.ray_segments(r.ref + [0.0, 0.0, 2000.0], np.array([130.0, 0.0, 0.0]), 0.0, 50.0)
    assert len(seg) < 100


def test_stacked_halfspace_regions_are_their_own_excess():
    """Tilted polytopes of 4 to 40 rows (those of up to 16 rows are evaluated stacked):
    the signed value of every pair is the region's own excess."""
    rng = np.random.default_rng(11)
    regions = []
    for i in range(60):
        pts = rng.normal(0, rng.uniform(5, 80), (int(rng.integers(4, 30)), 3))
        hull = ConvexHull(pts)
        A, off = hull.equations[:, :3], -hull.equations[:, 3]
        ref = pts.mean(axis=0)
        regions.append(Region(f"p{i}", ref + [i * 50.0, 0.0, 0.0],
                              (HalfPart(A, off - A @ ref),)))
    C = Clearance(regions)
    assert (C._hbucket >= 0).sum() > 10 and (C._hbucket < 0).sum() > 5
    k = rng.integers(0, len(regions), 4000)
    p = C.ref[k] + rng.normal(0, 60, (4000, 3))
    got = C.signed(k, p, np.zeros(4000))
    want = np.array([regions[j].excess((q - regions[j].ref)[None])[0]
                     for j, q in zip(k, p, strict=True)])
    assert got == pytest.approx(want, abs=1e-9)
