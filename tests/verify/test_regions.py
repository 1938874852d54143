"""The verifier's regions: the separating faces' bound on a segment's distance is a bound."""

import numpy as np

from avoidopt.verify import regions as rg
from avoidopt.verify.distance import distances


def test_the_faces_bound_never_exceeds_the_exact_distance():
    """Random polytopes (prisms, boxes, thin slabs at extreme aspect ratios) and random
    segments about them: the bound stays below cvxpy's exact distance, and equals the
    height over a flat roof for a segment above it."""
    rng = np.random.default_rng(5)
    checked = 0
    for n in range(60):
        k = int(rng.integers(4, 12))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, k))
        rx, ry = rng.uniform(1.0, 300.0, 2) if n % 3 else (rng.uniform(0.5, 2.0), 400.0)
        xy = np.column_stack([rx * np.cos(ang), ry * np.sin(ang)])
        h = float(rng.uniform(5.0, 120.0))
        region = rg.prism(f"p{n}", xy, 0.0, h)
        a = rng.uniform(-500.0, 500.0, (20, 3)) + region.ref
        e = rng.uniform(-300.0, 300.0, (20, 3))
        rel = a - region.ref
        bound = region.segment_bound(rel, rel + e)
        exact = distances(region, rel, e)
        assert exact.solved
        assert np.all(bound <= exact.distance_m + 1e-6)
        checked += int(np.sum(bound > 0))
        # a level segment 30 m over the roof: the roof's face alone bounds it by 30 m
        over = np.array([[0.0, 0.0, h + 30.0]]) - region.ref
        assert region.segment_bound(over, over + [[5.0, 0.0, 0.0]])[0] >= 30.0 - 1e-9
    assert checked > 300  # the bound is positive, not vacuous, on most far segments
