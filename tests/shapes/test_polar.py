"""polar_max reads the polar blocks as they declare themselves (issue 50, item 3).

Lemma 2: the largest ``d.y`` over the polar set is the gauge of ``d``; Proposition 1: with
``v.y >= 0`` it is the smallest gauge along the ray ``d + beta v``. Both are checked for
every atom kind against the atoms' own gauges, and for blocks whose coordinates are free
where the built-in ones are split, or whose scale is a weighted norm of a linear map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from avoidopt.shapes import (
    CanonicalPV,
    InfNormAtom,
    PolarBlock,
    polar_max,
    ray_min_gauge,
)
from avoidopt.shapes.blocks import NormTerm
from tests.shapes.test_atoms import ATOMS, H

RNG = np.random.default_rng(5)
POINTS = RNG.normal(scale=300.0, size=(6, 3))
DIRS = RNG.normal(size=(6, 3))


def _pv(*atoms) -> CanonicalPV:
    return CanonicalPV("s", "test", np.zeros(3), atoms)


def _check(pv: CanonicalPV, rel: float) -> None:
    for d, v in zip(POINTS, DIRS, strict=True):
        value, y = polar_max(pv, d)
        assert value == pytest.approx(float(pv.gauge(d)), rel=rel)
        assert float(d @ y) == pytest.approx(value, rel=1e-9)
        ray, _ = polar_max(pv, d, v)
        assert ray == pytest.approx(ray_min_gauge(pv, d, v), rel=rel, abs=1e-9)


@pytest.mark.parametrize("atom", [a for a, *_ in ATOMS], ids=lambda a: type(a).__name__)
def test_polar_max_is_the_gauge_and_the_rays_least_gauge(atom):
    polyhedral = atom.polyhedron() is not None
    _check(_pv(atom), rel=1e-7 if polyhedral else 1e-4)


def test_two_atoms_a_finite_cylinder():
    disc = ATOMS[0][0].__class__(np.array([[1 / 120, 0, 0], [0, 1 / 120, 0]]))
    slab = InfNormAtom(np.array([[0.0, 0.0, 1 / 40]]))
    _check(_pv(disc, slab), rel=1e-4)


@dataclass(frozen=True)
class _FreeOneNorm(PolarBlock):
    """An inf-norm atom's polar, written on free coordinates: ``||w||_1 <= t``."""

    def lower(self) -> np.ndarray:
        return np.full(self.size, -np.inf)

    def terms(self) -> tuple[NormTerm, ...]:
        return (NormTerm(1.0, 1.0),)


@dataclass(frozen=True)
class _Mapped(PolarBlock):
    """The same polar through a map: ``w = (u, s)``, ``u`` free, ``s >= 0`` unused (L drops it)."""

    def lower(self) -> np.ndarray:
        return np.array([-np.inf, -np.inf, -np.inf, 0.0])

    def terms(self) -> tuple[NormTerm, ...]:
        return (NormTerm(0.5, 1.0, 2.0 * np.eye(4)[:3]),)

    def columns(self, H: np.ndarray) -> np.ndarray:
        return np.hstack([H.T, np.zeros((3, 1))])


@dataclass(frozen=True)
class _Declared(InfNormAtom):
    block: type = _FreeOneNorm

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        return self.block(atom, start, self.rows + (self.block is _Mapped))


@pytest.mark.parametrize("block", [_FreeOneNorm, _Mapped], ids=lambda b: b.__name__)
def test_a_block_is_read_as_it_declares_itself(block):
    """Free coordinates under a 1-norm need bound variables; a map and a weight are applied.

    The inf-norm gauge, exactly (a linear program), both ways.
    """
    _check(_pv(_Declared(H, block)), rel=1e-7)


def test_a_block_that_declares_nothing_cannot_be_made():
    @dataclass(frozen=True)
    class Silent(PolarBlock):
        pass

    with pytest.raises(TypeError, match="abstract"):
        Silent(0, 0, 3)
