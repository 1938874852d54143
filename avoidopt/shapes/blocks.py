"""Polar blocks: an atom's coordinates of the polar set, each declaring what it is.

A block is ``w >= lower`` (0 or free per coordinate) with its scale, a sum of norm terms
``weight ||L w||_q``, at most ``t``; ``y = G w`` with its columns of ``G``. The atoms
(:mod:`avoidopt.shapes.atoms`) own theirs; ``polar_max``, the model's rows and the tests
read the declaration and nothing else.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NormTerm:
    """One term ``weight ||L w||_q`` of a polar block's scale.

    Attributes:
        weight: Its factor (> 0).
        q: Order of the norm (>= 1, inf included).
        L: Linear map (rows x the block's size) applied to the block's coordinates; None:
            the coordinates themselves.
    """

    weight: float
    q: float
    L: np.ndarray | None = None

    def value(self, w: np.ndarray) -> float:
        """``weight ||L w||_q``."""
        x = np.asarray(w, float) if self.L is None else self.L @ np.asarray(w, float)
        return float(self.weight * np.linalg.norm(x, ord=self.q))

    def gradient(self, w: np.ndarray) -> np.ndarray:
        """A (sub)gradient of :meth:`value` with respect to ``w``."""
        w = np.asarray(w, float)
        x = w if self.L is None else self.L @ w
        nrm = float(np.linalg.norm(x, ord=self.q))
        g = np.zeros_like(x)
        if nrm > 0:
            if np.isinf(self.q):
                r = int(np.argmax(np.abs(x)))
                g[r] = np.sign(x[r])
            else:
                g = np.sign(x) * (np.abs(x) / nrm) ** (self.q - 1.0)
        g = self.weight * g
        return g if self.L is None else self.L.T @ g


@dataclass(frozen=True)
class PolarBlock(ABC):
    """One atom's coordinates of the polar set, declared: ``w >= lower``, ``scale(w) <= t``.

    A block says everything a consumer needs (ARCHITECTURE.md section 2): its coordinates'
    columns of ``G`` (:meth:`columns`, ``y = G w``), a lower bound per coordinate
    (:meth:`lower`: 0 or -inf), and its scale as a sum of norm terms (:meth:`terms`,
    ``sum_i weight_i ||L_i w||_{q_i}``). :func:`~avoidopt.shapes.polar.polar_max`, the
    model's rows (:mod:`avoidopt.ocp.polar`) and the tests read these and nothing else.

    Attributes:
        atom: Index of the atom within its PV.
        start: First coordinate index within the PV's polar coordinates.
        size: Number of coordinates.
    """

    atom: int
    start: int
    size: int

    @abstractmethod
    def lower(self) -> np.ndarray:
        """Lower bound of each coordinate (size,): 0 (nonnegative) or -inf (free)."""

    @abstractmethod
    def terms(self) -> tuple[NormTerm, ...]:
        """The norm terms whose sum is the block's scale."""

    @property
    def q(self) -> float:
        """The order of a block whose scale is one norm of its coordinates.

        Raises:
            ValueError: A block of several terms, or of a norm of a linear map.
        """
        terms = self.terms()
        if len(terms) != 1 or terms[0].L is not None or terms[0].weight != 1.0:
            raise ValueError(f"{type(self).__name__}'s scale is no single norm of w")
        return terms[0].q

    @property
    def coords(self) -> range:
        """The block's coordinate indices within its PV."""
        return range(self.start, self.start + self.size)

    def columns(self, H: np.ndarray) -> np.ndarray:
        """The block's columns of ``G`` (3 x size), ``y = G w``."""
        return H.T

    def scale(self, w: np.ndarray) -> float:
        """Smallest ``t`` with ``w`` (the block's coordinates, above :meth:`lower`) in the block."""
        return float(sum(term.value(w) for term in self.terms()))

    def scale_gradient(self, w: np.ndarray) -> np.ndarray:
        """A (sub)gradient of :meth:`scale` with respect to ``w``."""
        return np.sum([term.gradient(w) for term in self.terms()], axis=0)


_FREE = float("-inf")


@dataclass(frozen=True)
class TwoNormPolar(PolarBlock):
    """Polar block of a 2-norm atom: free ``w`` (rows of H), ``||w||_2 <= t``."""

    def lower(self) -> np.ndarray:
        """Free coordinates."""
        return np.full(self.size, _FREE)

    def terms(self) -> tuple[NormTerm, ...]:
        """``||w||_2``."""
        return (NormTerm(1.0, 2.0),)


@dataclass(frozen=True)
class _SplitPolar(PolarBlock):
    """A block on split coordinates ``w+, w- >= 0`` (2 x rows): columns ``[H^T, -H^T]``."""

    def lower(self) -> np.ndarray:
        """Nonnegative split coordinates."""
        return np.zeros(self.size)

    def columns(self, H: np.ndarray) -> np.ndarray:
        """The block's columns of ``G``: ``[H^T, -H^T]``."""
        return np.hstack([H.T, -H.T])


@dataclass(frozen=True)
class PNormPolar(_SplitPolar):
    """Polar block of a p-norm atom: ``w+, w- >= 0`` (2 x rows), ``||w||_q <= t``, 1/p + 1/q = 1."""

    dual: float = 2.0

    def terms(self) -> tuple[NormTerm, ...]:
        """``||w||_q``."""
        return (NormTerm(1.0, self.dual),)


@dataclass(frozen=True)
class InfNormPolar(_SplitPolar):
    """Polar block of an inf-norm atom (dual 1-norm): ``w+, w- >= 0`` (2 x rows), ``sum w <= t``."""

    def terms(self) -> tuple[NormTerm, ...]:
        """``||w||_1`` (their sum)."""
        return (NormTerm(1.0, 1.0),)


@dataclass(frozen=True)
class OneNormPolar(PolarBlock):
    """Polar block of a 1-norm atom (dual inf-norm): free ``w`` (rows of H), ``|w_a| <= t``."""

    def lower(self) -> np.ndarray:
        """Free coordinates."""
        return np.full(self.size, _FREE)

    def terms(self) -> tuple[NormTerm, ...]:
        """``||w||_inf``."""
        return (NormTerm(1.0, np.inf),)


@dataclass(frozen=True)
class HalfspacePolar(PolarBlock):
    """Polar block of a halfspace block: ``z >= 0`` (rows of H), ``sum z <= t``."""

    def lower(self) -> np.ndarray:
        """Nonnegative coordinates."""
        return np.zeros(self.size)

    def terms(self) -> tuple[NormTerm, ...]:
        """``||z||_1`` (their sum)."""
        return (NormTerm(1.0, 1.0),)


