"""The verifier's parts: each kind's own bounds against brute force, and records it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from avoidopt.shapes.capsule import Capsule
from avoidopt.verify.distance import distances
from avoidopt.verify.geometry import GAP_ROUNDING
from avoidopt.verify.parts import CapsulePart, from_atom
from avoidopt.verify.regions import Region, from_record

RNG = np.random.default_rng(21)
U = np.array([0.6, 0.0, 0.8])
PART = CapsulePart(U, 250.0, 30.0)
REGION = Region("wire", np.zeros(3), (PART,), radius_m=280.0)


def _brute_distance(p: np.ndarray, n: int = 20001) -> np.ndarray:
    """Distance from points (k, 3) to the capsule, over a fine sampling of its axis."""
    axis = np.linspace(-250.0, 250.0, n)[:, None] * U
    return np.linalg.norm(p[:, None, :] - axis[None], axis=2).min(axis=1) - 30.0


def test_a_capsule_part_is_its_distance():
    d = RNG.normal(scale=200.0, size=(400, 3))
    exact = _brute_distance(d)
    assert np.allclose(PART.excess(d), exact, atol=1e-3)  # the sampling's own error
    assert np.all(PART.excess(d) <= exact + 1e-9)
    inside = exact < 0
    assert np.allclose(REGION.depth_bound(d[inside]), -exact[inside], atol=1e-3)


def _point_to_axis(p: np.ndarray) -> np.ndarray:
    """Distance from points (k, 3) to the axis segment, by clipping (not the part's code)."""
    along = np.clip(p @ U, -250.0, 250.0)
    return np.linalg.norm(p - along[:, None] * U, axis=1)


def test_a_segments_bound_is_the_segments_distance():
    """Against the least point-to-axis distance over 20,001 points of each segment."""
    a = RNG.normal(scale=300.0, size=(200, 3))
    b = a + RNG.normal(scale=150.0, size=(200, 3))
    b[:20] = a[:20]  # points
    b[20:40] = a[20:40] + 90.0 * U  # parallel to the axis
    s = np.linspace(0.0, 1.0, 20001)
    brute = np.array([_point_to_axis(a[k] + s[:, None] * (b[k] - a[k])).min()
                      for k in range(len(a))]) - 30.0
    bound = REGION.segment_bound(a, b)
    assert np.all(bound <= brute + 1e-9)
    # the points are 1/20,000 of a segment apart, the distance 1-Lipschitz along it; less
    # the bound's rounding allowance (GAP_ROUNDING of the coordinates' size)
    step = np.linalg.norm(b - a, axis=1) / 20000.0
    allowance = GAP_ROUNDING * (np.maximum(np.abs(a).max(axis=1), np.abs(b).max(axis=1))
                                + 250.0 + 30.0)
    assert np.all(bound >= brute - step - allowance - 1e-9)


def test_the_conic_program_agrees_with_the_closed_form():
    a = RNG.normal(scale=400.0, size=(12, 3))
    e = RNG.normal(scale=100.0, size=(12, 3))
    got = distances(REGION, a, e)
    assert got.solved
    exact = REGION.segment_bound(a, a + e)
    out = exact > 1e-3
    assert np.allclose(got.distance_m[out], exact[out], atol=1e-5)


def test_the_verifier_reads_the_optimisers_record_as_the_same_capsule():
    pv = Capsule(np.array([0.0, 0.0, 100.0]), np.array([400.0, 300.0, 400.0]), 25.0).canonical("c")
    region = from_record(pv.to_record())
    p = pv.center + RNG.normal(scale=300.0, size=(2000, 3))
    assert np.array_equal(region.excess(p - region.ref) < 0, pv.contains(p))
    assert np.allclose(region.parts[0].gauge(p - region.ref), pv.gauge(p), rtol=1e-12)
    assert region.radius_m == pytest.approx(pv.radius_m, rel=1e-8)


def test_records_the_verifier_cannot_read_are_refused():
    H = np.eye(3) / 30.0
    with pytest.raises(ValueError, match="unknown atom norm 'tube'"):
        from_atom({"norm": "tube", "H": H.tolist()})
    with pytest.raises(ValueError, match="proportion"):
        from_atom({"norm": "capsule", "H": H.tolist()})
    doctored = H.copy()
    doctored[2] *= 3.0  # a thinner tube on one side than the radius the axis row gives
    with pytest.raises(ValueError, match="orthogonal rows of one length"):
        from_atom({"norm": "capsule", "H": doctored.tolist(), "params": {"proportion": 2.0}})


def test_nearly_parallel_segments_keep_the_bound_below_the_distance():
    """Review: a 10 km segment crossing a 1 cm wire at 9e-7 rad gave -0.0055 m, not -0.01."""
    u = np.array([1.0, 0.0, 0.0])
    wire = CapsulePart(u, 5000.0, 0.01)
    rng = np.random.default_rng(3)
    for theta in np.geomspace(1e-12, 1e-2, 60):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        axis, across = R[:, 0], R[:, 1]
        part = CapsulePart(axis, 5000.0, 0.01)
        d = np.cos(theta) * axis + np.sin(theta) * across
        for length in (100.0, 1e4, 1e5):
            mid = rng.uniform(-0.9, 0.9) * 5000.0 * axis  # crosses the axis there
            bound = part.separation((mid - length / 2 * d)[None], (mid + length / 2 * d)[None])
            assert bound[0] <= -0.01, (theta, length)
    point = wire.separation(np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, 5.0]]))[0]
    assert 5.0 - 0.01 - 1e-3 <= point <= 5.0 - 0.01  # less its rounding allowance


def test_a_capsule_of_no_length_is_a_ball_to_the_verifier():
    """Review: proportion 0 (a ball, which the optimiser's atom accepts) gave NaN bounds."""
    ball = from_atom({"norm": "capsule", "H": (np.eye(3) / 20.0).tolist(),
                      "params": {"proportion": 0.0}})
    a = np.array([[100.0, 0, 0], [0, 0, 0]])
    b = np.array([[100.0, 50.0, 0], [0, 0, 0]])
    assert np.allclose(ball.separation(a, b), [80.0, -20.0], atol=1e-4)
    assert ball.radius() == 20.0


@pytest.mark.parametrize("H", [np.zeros((3, 3)), np.full((3, 3), np.nan),
                               np.array([[1.0, 0, 0], [1.0, 1.0, 0], [0, 0, 1.0]]) * 1e-170])
def test_a_capsule_record_of_no_size_is_refused(H):
    """Review: H whose Gram matrix underflows passed the orthogonality test (u = NaN)."""
    with pytest.raises(ValueError, match="capsule atom's H"):
        from_atom({"norm": "capsule", "H": H.tolist(), "params": {"proportion": 1.0}})
