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


def test_a_finite_cylinder_from_a_record_has_a_bounding_ball_and_far_ones_need_no_program(
        solved, monkeypatch):
    """A disc atom and a slab atom bound nothing alone, together they do: the region read
    from a record has a finite radius that holds the whole cylinder (rim corners at the
    extreme aspect ratios), so a far cylinder is bounded, not a conic program each (2,000
    cylinders 3-20 km away took 33 s to certify, 4,001 programs)."""
    from avoidopt.shapes import Cylinder
    from avoidopt.verify import certificate

    rng = np.random.default_rng(2)
    for r, h in [(0.5, 400.0), (300.0, 1.0), (40.0, 60.0)]:
        pv = Cylinder(np.array([10.0, -20.0]), r, 5.0, h).canonical("c").to_record()
        region = rg.from_record(pv)
        ang = rng.uniform(0, 2 * np.pi, 50)
        rim = np.column_stack([10 + r * np.cos(ang), -20 + r * np.sin(ang),
                               rng.choice([5.0, 5.0 + h], 50)])
        assert np.linalg.norm(rim - region.ref, axis=1).max() <= region.radius_m
        assert region.radius_m <= np.sqrt(2.0) * max(r, h / 2) * (1 + 1e-12)
    _, _, record = solved("hemisphere")
    far = [Cylinder(np.array([9000.0 + 500.0 * k, -7000.0]), 40.0, 0.0, 80.0)
           .canonical(f"far{k}").to_record() for k in range(20)]
    doctored = {**record, "prohibited_volumes": record["prohibited_volumes"] + far}
    calls = []
    real = certificate.distances
    monkeypatch.setattr(certificate, "distances",
                        lambda region, *a, **k: calls.append(region.name) or real(region, *a, **k))
    cert = certificate.certify(doctored)
    assert cert["clearance"]["passed"]
    assert not [n for n in calls if n.startswith("far")]
    assert all(cert["clearance"]["pvs"][f"far{k}"]["min_m"] > 5000.0 for k in range(20))
