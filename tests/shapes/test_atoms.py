import numpy as np
import pytest

from avoidopt.shapes import (
    HalfspaceAtom,
    HalfspacePolar,
    InfNormAtom,
    InfNormPolar,
    OneNormAtom,
    OneNormPolar,
    PNormAtom,
    PNormPolar,
    TwoNormAtom,
    TwoNormPolar,
    make_atom,
)

RNG = np.random.default_rng(3)
H = RNG.normal(size=(3, 3)) / 100.0

ATOMS = [(TwoNormAtom(H), TwoNormPolar, lambda hd: np.linalg.norm(hd, axis=-1)),
         (PNormAtom(H, 4.0), PNormPolar, lambda hd: np.linalg.norm(hd, 4.0, axis=-1)),
         (InfNormAtom(H), InfNormPolar, lambda hd: np.abs(hd).max(axis=-1)),
         (OneNormAtom(H), OneNormPolar, lambda hd: np.abs(hd).sum(axis=-1)),
         (HalfspaceAtom(H), HalfspacePolar, lambda hd: np.maximum(hd.max(axis=-1), 0.0))]


@pytest.mark.parametrize("atom, block_type, gauge", ATOMS, ids=lambda a: type(a).__name__)
def test_atom_owns_its_gauge_lipschitz_and_polar_block(atom, block_type, gauge):
    d = RNG.normal(scale=300.0, size=(500, 3))
    assert np.allclose(atom.gauge(d), gauge(d @ H.T))
    e = RNG.normal(scale=30.0, size=(500, 3))
    assert np.all(np.abs(atom.gauge(d + e) - atom.gauge(d))
                  <= atom.lipschitz * np.linalg.norm(e, axis=1) + 1e-12)
    block = atom.polar_block(0, 0)
    assert type(block) is block_type
    assert block.columns(atom.H).shape == (3, block.size)
    # every polar point y = G w with scale(w) <= 1 satisfies y.d <= gauge(d) (Lemma 2)
    for _ in range(50):
        w = RNG.normal(size=block.size)
        w = np.where(block.lower() >= 0, np.abs(w), w)
        y = block.columns(atom.H) @ (w / block.scale(w))
        assert np.all(d @ y <= atom.gauge(d) + 1e-9)
    again = make_atom(atom.to_record()["norm"], atom.H)
    assert type(again) is type(atom) and np.array_equal(again.H, atom.H)


def test_polyhedral_atoms_describe_their_sets():
    d = RNG.normal(scale=300.0, size=(2000, 3))
    for atom, *_ in ATOMS:
        poly = atom.polyhedron()
        if atom.is_smooth:
            assert poly is None
            continue
        A, b = poly
        assert np.array_equal((d @ A.T <= b).all(axis=1), atom.gauge(d) <= 1.0)


def test_unknown_norm_is_refused():
    with pytest.raises(ValueError, match="unknown atom norm"):
        make_atom("two", H)
    with pytest.raises(ValueError, match=">= 1"):
        make_atom("0.5", H)


@pytest.mark.parametrize("atom, block_type, gauge", ATOMS, ids=lambda a: type(a).__name__)
def test_polar_point_attains_the_gauge(atom, block_type, gauge):
    block = atom.polar_block(0, 0)
    for d in RNG.normal(scale=300.0, size=(50, 3)):
        w = atom.polar_point(d)
        y = block.columns(atom.H) @ w
        assert float(d @ y) == pytest.approx(float(atom.gauge(d)), rel=1e-9, abs=1e-12)
        assert block.scale(w) <= 1.0 + 1e-12 and np.all(w >= block.lower())
