"""The capsule kind: its closed-form gauge, polar block and record, against its definition.

A capsule is every point within r of a segment; its gauge at d is the lam with d / lam at
distance exactly r from the segment (scaled by lam about the centre). The tests measure
that distance directly, not through any of the kind's code.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from avoidopt.errors import ShapeError
from avoidopt.shapes import make_atom, polar_max, ray_min_gauge
from avoidopt.shapes.capsule import Capsule, CapsuleAtom, CapsulePolar

RNG = np.random.default_rng(8)
P0, P1, R = np.array([100.0, -40.0, 300.0]), np.array([700.0, 260.0, 520.0]), 35.0


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    s = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * (b - a)), axis=1)


@pytest.fixture(scope="module")
def pv():
    return Capsule(P0, P1, R).canonical("wire")


def test_the_gauge_scales_each_point_onto_the_surface(pv):
    """d / gauge(d) lies r from the segment scaled by 1 / gauge about the centre."""
    c = pv.center
    d = RNG.normal(scale=400.0, size=(3000, 3))
    d[:500] *= 0.05  # deep inside too
    g = pv.atoms[0].gauge(d)
    on = _segment_distance(d / g[:, None], P0 - c, P1 - c)
    assert np.allclose(on, R, rtol=1e-12, atol=1e-9)
    inside = _segment_distance(c + d, P0, P1) < R
    assert np.array_equal(pv.contains(c + d), inside)


def test_the_gauge_is_lipschitz_and_the_radius_bounds_the_set(pv):
    d = RNG.normal(scale=400.0, size=(2000, 3))
    e = RNG.normal(scale=20.0, size=(2000, 3))
    atom = pv.atoms[0]
    assert np.all(np.abs(atom.gauge(d + e) - atom.gauge(d))
                  <= atom.lipschitz * np.linalg.norm(e, axis=1) + 1e-12)
    assert pv.radius_m == pytest.approx(np.linalg.norm(P1 - P0) / 2 + R)
    assert pv.highest_m == pytest.approx(max(P0[2], P1[2]) + R)


def test_polar_points_attain_the_gauge_and_lie_in_the_block(pv):
    atom = pv.atoms[0]
    block = atom.polar_block(0, 0)
    assert isinstance(block, CapsulePolar)
    G = block.columns(atom.H)
    for d in RNG.normal(scale=400.0, size=(300, 3)):
        w = atom.polar_point(d)
        assert float(d @ (G @ w)) == pytest.approx(float(atom.gauge(d)), rel=1e-12)
        assert block.scale(w) <= 1.0 + 1e-12 and np.all(w >= block.lower())
    # Lemma 2 the other way: no polar point separates more than the gauge
    for _ in range(300):
        w = RNG.normal(size=4)
        w[:2] = np.abs(w[:2])
        y = G @ (w / block.scale(w))
        d = RNG.normal(scale=400.0, size=(20, 3))
        assert np.all(d @ y <= atom.gauge(d) + 1e-12)


def test_polar_max_reads_the_declared_block(pv):
    """Free normals, a split axis, a weighted sum beside a 2-norm: SLSQP on the terms."""
    for d, v in zip(RNG.normal(scale=400.0, size=(5, 3)), RNG.normal(size=(5, 3)), strict=True):
        value, _ = polar_max(pv, d)
        assert value == pytest.approx(float(pv.atoms[0].gauge(d)), rel=1e-5)
        ray, _ = polar_max(pv, d, v)
        assert ray == pytest.approx(ray_min_gauge(pv, d, v), rel=1e-5, abs=1e-9)


def test_the_record_carries_the_proportion_and_rebuilds_the_atom(pv):
    rec = json.loads(json.dumps(pv.to_record()))
    atom = rec["atoms"][0]
    assert atom["norm"] == "capsule"
    assert atom["params"] == {"proportion": pytest.approx(np.linalg.norm(P1 - P0) / 2 / R)}
    again = make_atom(atom["norm"], np.asarray(atom["H"]), atom["params"])
    assert isinstance(again, CapsuleAtom) and again.proportion == pv.atoms[0].proportion
    d = RNG.normal(scale=400.0, size=(100, 3))
    assert np.array_equal(again.gauge(d), pv.atoms[0].gauge(d))
    assert again.structure == ["capsule", 3, {"proportion": again.proportion}]


def test_bad_capsules_are_refused():
    with pytest.raises(ShapeError, match="no length"):
        Capsule(P0, P0, R).canonical("x")
    with pytest.raises(ShapeError, match="radius_m"):
        Capsule(P0, P1, 0.0).canonical("x")
    with pytest.raises(ValueError, match="proportion"):
        CapsuleAtom(np.eye(3), -1.0)
    with pytest.raises(ValueError, match="3 x 3"):
        CapsuleAtom(np.eye(3)[:2], 1.0)
