"""Atoms of the canonical PV form, one class each, and the polar blocks they own.

An atom is one convex condition ``gamma(d) <= 1`` on the offset ``d`` (m) from a PV's
centre, with shape matrix ``H`` (rows x 3, 1/m):

* :class:`TwoNormAtom` ``||H d||_2``, :class:`PNormAtom` ``||H d||_p`` (1 < p < inf),
  :class:`InfNormAtom` ``||H d||_inf``, :class:`OneNormAtom` ``||H d||_1``,
* :class:`HalfspaceAtom` ``max(0, max_r (H d)_r)`` (a polytope block ``H d <= 1``).

Each atom owns its gauge, its Lipschitz constant, its polyhedral description where it has
one, its params (numbers besides ``H``, carried by records) and its polar block
(:mod:`avoidopt.shapes.blocks`): the coordinates ``w`` with ``y = columns(H) w`` that span
its part of the polar set, declared (ARCHITECTURE.md section 2). The transcription maps
block types to Pyomo rows (:mod:`avoidopt.ocp.polar`); the independent verifier uses none
of this.

The one place a norm is named by a string is :func:`make_atom`, at the YAML and record
boundary.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from avoidopt.shapes.blocks import (
    HalfspacePolar,
    InfNormPolar,
    OneNormPolar,
    PNormPolar,
    PolarBlock,
    TwoNormPolar,
)


def dual_order(p: float) -> float:
    """Hölder conjugate q of p, with 1/p + 1/q = 1."""
    if p == 1.0:
        return np.inf
    if np.isinf(p):
        return 1.0
    return p / (p - 1.0)


# ---- atoms ----

ATOM_TYPES: dict[str, type[Atom]] = {}
"""Atom name in records -> its class (every subclass with a ``norm`` name adds itself)."""


@dataclass(frozen=True)
class Atom(ABC):
    """One atom ``gamma(d) <= 1`` of a canonical PV.

    Attributes:
        H: Shape matrix (rows x 3), in 1/m.
    """

    H: np.ndarray
    norm: ClassVar[str] = ""
    """The atom's name in records and YAML: ``"1"``, ``"2"``, ``"inf"``, ``"halfspace"``."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        name = cls.__dict__.get("norm")
        if isinstance(name, str) and name:  # a named atom: records rebuild it by its name
            ATOM_TYPES.setdefault(name, cls)

    def __post_init__(self) -> None:
        H = np.asarray(self.H, dtype=float)
        if H.ndim < 2:  # np.atleast_2d, without its cost per call
            H = H.reshape(1, -1)
        if H.ndim != 2 or H.shape[1] != 3 or H.shape[0] < 1:
            raise ValueError(f"atom H must be (rows x 3), got shape {H.shape}")
        if not np.isfinite(H).all():
            raise ValueError("atom H has non-finite entries")
        H.setflags(write=False)
        object.__setattr__(self, "H", H)

    @property
    def rows(self) -> int:
        """Number of rows of ``H``."""
        return self.H.shape[0]

    @property
    def is_smooth(self) -> bool:
        """Whether the gauge is differentiable away from 0 (the 2-norm and 1 < p < inf)."""
        return False

    @property
    def is_round(self) -> bool:
        """Whether the gauge is a multiple of a Euclidean norm (a ball or a round cylinder).

        Then every polar point on the polar set's boundary has ``|y| = L``, so the gauge
        exceeds 1 by exactly ``L`` times the distance outside the atom.
        """
        return False

    @abstractmethod
    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in metres; dimensionless."""

    @property
    @abstractmethod
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""

    @abstractmethod
    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block, numbered ``atom`` in its PV, coordinates from ``start``."""

    def polyhedron(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, b)`` with the atom's set ``{d : A d <= b}``; None for a curved atom."""
        return None

    @abstractmethod
    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """The polar point that separates the offset ``d`` best (Lemma 2).

        Block coordinates ``w`` (at scale 1) of a ``y = columns(H) w`` with
        ``d^T y = gauge(d)``.
        """

    def params(self) -> dict[str, float]:
        """The atom's numbers besides ``H`` (m or dimensionless, named with their unit)."""
        return {}

    @property
    def structure(self) -> list:
        """Everything a model's rows bake in: the name, the rows and the params (JSON data).

        Two atoms of one structure differ only in numbers the model holds as parameters
        (``H``); the structure keys of PVs, slots and compiled libraries are made of it.
        """
        out: list = [self.norm, self.rows]
        if params := self.params():
            out.append({k: float(v) for k, v in sorted(params.items())})
        return out

    def to_record(self) -> dict[str, Any]:
        """JSON form: ``{"norm": ..., "H": [[...], ...]}``, and ``"params"`` when it has any."""
        out: dict[str, Any] = {"norm": self.norm, "H": self.H.tolist()}
        if params := self.params():
            out["params"] = {k: float(v) for k, v in params.items()}
        return out

    def _row_norms(self) -> np.ndarray:
        return np.linalg.norm(self.H, axis=1)


@dataclass(frozen=True)
class TwoNormAtom(Atom):
    """``||H d||_2 <= 1``: an ellipsoid (or a disc, with two rows)."""

    norm: ClassVar[str] = "2"

    @property
    def is_smooth(self) -> bool:
        """Differentiable away from 0."""
        return True

    @property
    def is_round(self) -> bool:
        """Whether the rows of ``H`` are orthogonal and of one length (``H H^T = s^2 I``)."""
        HHt = self.H @ self.H.T
        s2 = float(HHt[0, 0])
        return s2 > 0.0 and bool(np.allclose(HHt, s2 * np.eye(self.rows), rtol=0.0,
                                             atol=1e-12 * s2))

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m."""
        return np.linalg.norm(np.asarray(d, dtype=float) @ self.H.T, axis=-1)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""
        return float(np.linalg.norm(self.H, 2))

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """``H d / ||H d||``."""
        hd = self.H @ np.asarray(d, dtype=float)
        n = float(np.linalg.norm(hd))
        return hd / n if n > 0 else np.zeros_like(hd)

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block."""
        return TwoNormPolar(atom, start, self.rows)


@dataclass(frozen=True)
class PNormAtom(Atom):
    """``||H d||_p <= 1`` for a general order 1 < p < inf."""

    p: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1.0 < float(self.p) < np.inf:
            raise ValueError(f"a p-norm atom needs 1 < p < inf, got {self.p!r}")

    @property
    def norm(self) -> str:  # type: ignore[override]
        """The order as a string, e.g. ``"4.0"``."""
        return repr(float(self.p))

    @property
    def is_smooth(self) -> bool:
        """Differentiable away from 0."""
        return True

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m."""
        return np.linalg.norm(np.asarray(d, dtype=float) @ self.H.T, ord=self.p, axis=-1)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""
        # ||H d||_p <= ||H d||_1 <= sum_r ||h_r|| ||d||
        return float(self._row_norms().sum())

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """Hölder's equality case, split into ``w+, w-``."""
        hd = self.H @ np.asarray(d, dtype=float)
        n = float(np.linalg.norm(hd, ord=self.p))
        w = np.sign(hd) * (np.abs(hd) / n) ** (self.p - 1.0) if n > 0 else np.zeros_like(hd)
        return np.concatenate([np.maximum(w, 0.0), np.maximum(-w, 0.0)])

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block."""
        return PNormPolar(atom, start, 2 * self.rows, dual_order(float(self.p)))


@dataclass(frozen=True)
class InfNormAtom(Atom):
    """``||H d||_inf <= 1``: a box (or a slab, with one row)."""

    norm: ClassVar[str] = "inf"

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m."""
        return np.abs(np.asarray(d, dtype=float) @ self.H.T).max(axis=-1)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""
        return float(self._row_norms().max())

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """One at the largest ``|(H d)_r|``, on the side of its sign."""
        hd = self.H @ np.asarray(d, dtype=float)
        w = np.zeros(2 * self.rows)
        r = int(np.argmax(np.abs(hd)))
        w[r if hd[r] >= 0 else self.rows + r] = 1.0
        return w

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block."""
        return InfNormPolar(atom, start, 2 * self.rows)

    def polyhedron(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with the atom's set ``{d : A d <= b}``."""
        return np.vstack([self.H, -self.H]), np.ones(2 * self.rows)


@dataclass(frozen=True)
class OneNormAtom(Atom):
    """``||H d||_1 <= 1``: a cross-polytope."""

    norm: ClassVar[str] = "1"

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m."""
        return np.abs(np.asarray(d, dtype=float) @ self.H.T).sum(axis=-1)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""
        return float(self._row_norms().sum())

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """``sign(H d)``."""
        return np.sign(self.H @ np.asarray(d, dtype=float))

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block."""
        return OneNormPolar(atom, start, self.rows)

    def polyhedron(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with the atom's set ``{d : A d <= b}``."""
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=self.rows)))
        return signs @ self.H, np.ones(len(signs))


@dataclass(frozen=True)
class HalfspaceAtom(Atom):
    """``H d <= 1``: a polytope block; its gauge is ``max(0, max_r (H d)_r)``."""

    norm: ClassVar[str] = "halfspace"

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m."""
        return np.maximum((np.asarray(d, dtype=float) @ self.H.T).max(axis=-1), 0.0)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge."""
        return float(self._row_norms().max())

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """One at the largest ``(H d)_r`` if it is positive."""
        hd = self.H @ np.asarray(d, dtype=float)
        w = np.zeros(self.rows)
        r = int(np.argmax(hd))
        if hd[r] > 0:
            w[r] = 1.0
        return w

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The atom's polar block."""
        return HalfspacePolar(atom, start, self.rows)

    def polyhedron(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with the atom's set ``{d : A d <= b}``."""
        return self.H, np.ones(self.rows)


def norm_atom(p: float, H: np.ndarray) -> Atom:
    """The norm atom ``||H d||_p <= 1`` of order ``p >= 1`` (``inf`` allowed)."""
    p = float(p)
    if not p >= 1.0:
        raise ValueError(f"norm order must be >= 1, got {p!r}")
    if p == 1.0:
        return OneNormAtom(H)
    if p == 2.0:
        return TwoNormAtom(H)
    if np.isinf(p):
        return InfNormAtom(H)
    return PNormAtom(H, p)


def make_atom(norm: str, H: np.ndarray, params: dict[str, float] | None = None) -> Atom:
    """The atom a record or YAML names, with its ``params`` (:meth:`Atom.params`).

    ``"1"``, ``"2"``, ``"inf"``, ``"halfspace"``, a number ``p``, or any name in
    :data:`ATOM_TYPES`.
    """
    cls = ATOM_TYPES.get(norm)
    if cls is not None:
        return cls(H, **(params or {}))
    try:
        p = np.inf if norm == "inf" else float(norm)
    except (TypeError, ValueError):
        raise ValueError(f"unknown atom norm {norm!r}") from None
    return norm_atom(p, H)
