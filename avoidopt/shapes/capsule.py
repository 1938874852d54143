"""A capsule: every point within a radius of a segment (pipes, guy wires, flight corridors).

In the frame of its shape matrix ``H`` (rows ``u / r``, ``e1 / r``, ``e2 / r``: the axis
and two normals, over the radius ``r``) the capsule is the unit ball swept along the
axis from ``-k`` to ``k``, with ``k = a / r`` its *proportion* (``a`` the half-length).
For ``x = H d``, ``p = |x_0|`` and ``s = |(x_1, x_2)|``, its gauge is

    s                                          where p <= k s (beside the axis),
    (p^2 + s^2) / (k p + sqrt(p^2 + s^2 - k^2 s^2))   elsewhere (over an end cap),

the smallest ``lambda`` with ``x`` in ``lambda`` times the capsule. Its support function is
``a |u.y| + r |y|``, so its polar set is ``{ y : k |x_0(y)| + |x(y)| <= 1 }`` with
``x(y) = r Q^T y``: the block :class:`CapsulePolar`, with the axis coordinate split
``w+ - w-`` (both >= 0) and the normals free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from avoidopt.errors import ShapeError
from avoidopt.shapes.atoms import Atom
from avoidopt.shapes.blocks import NormTerm, PolarBlock
from avoidopt.shapes.canonical import CanonicalPV

_SUM = np.array([[1.0, 1.0, 0.0, 0.0]])
_SPLIT = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CapsulePolar(PolarBlock):
    """``w = (w+, w-, w1, w2)``: ``k (w+ + w-) + |(w+ - w-, w1, w2)|_2 <= t``, ``w+-`` >= 0.

    Attributes:
        proportion: The capsule's ``k`` = half-length over radius (baked into its row).
    """

    proportion: float = 0.0

    def lower(self) -> np.ndarray:
        """The split axis coordinates are >= 0, the normals free."""
        return np.array([0.0, 0.0, -np.inf, -np.inf])

    def terms(self) -> tuple[NormTerm, ...]:
        """``k (w+ + w-)`` and ``|(w+ - w-, w1, w2)|_2``."""
        return NormTerm(self.proportion, 1.0, _SUM), NormTerm(1.0, 2.0, _SPLIT)

    def columns(self, H: np.ndarray) -> np.ndarray:
        """``y = H^T (w+ - w-, w1, w2)``: columns ``h_0, -h_0, h_1, h_2``."""
        return np.column_stack([H[0], -H[0], H[1], H[2]])


@dataclass(frozen=True)
class CapsuleAtom(Atom):
    """The capsule of proportion ``k`` in the frame ``H`` (3 x 3, orthogonal rows of 1/r).

    Attributes:
        proportion: Half-length over radius (>= 0; 0 is a ball).
    """

    proportion: float = 0.0
    norm: ClassVar[str] = "capsule"

    def __post_init__(self) -> None:
        super().__post_init__()
        k = float(self.proportion)
        if not (np.isfinite(k) and k >= 0.0):
            raise ValueError(f"a capsule's proportion must be finite and >= 0, got {k!r}")
        object.__setattr__(self, "proportion", k)
        if self.H.shape != (3, 3):
            raise ValueError(f"a capsule atom's H is 3 x 3, got {self.H.shape}")

    def params(self) -> dict[str, float]:
        """``{"proportion": k}``."""
        return {"proportion": self.proportion}

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """Atom gauge of offsets ``d`` (..., 3) in m (the module's closed form)."""
        x = np.asarray(d, dtype=float) @ self.H.T
        p = np.abs(x[..., 0])
        s = np.hypot(x[..., 1], x[..., 2])
        k = self.proportion
        r2 = p * p + s * s
        with np.errstate(invalid="ignore", divide="ignore"):
            cap = r2 / (k * p + np.sqrt(np.maximum(r2 - (k * s) ** 2, 0.0)))
        return np.where(p <= k * s, s, np.where(r2 > 0.0, cap, 0.0))

    @property
    def lipschitz(self) -> float:
        """``1 / r``: every polar point has ``|y| <= 1 / r``."""
        return float(np.linalg.norm(self.H, 2))

    def polar_point(self, d: np.ndarray) -> np.ndarray:
        """The outward normal at ``d / gauge`` over its support: ``w`` of scale 1."""
        x = self.H @ np.asarray(d, dtype=float)
        g = float(self.gauge(np.asarray(d, dtype=float)))
        if g <= 0.0:
            return np.zeros(4)
        k = self.proportion
        z = x / g  # on the unit capsule's boundary
        n = z - np.array([np.clip(z[0], -k, k), 0.0, 0.0])  # from the nearest axis point
        n = n / max(float(np.linalg.norm(n)), 1e-300)
        y = n / (k * abs(n[0]) + 1.0)
        return np.array([max(y[0], 0.0), max(-y[0], 0.0), y[1], y[2]])

    def polar_block(self, atom: int, start: int) -> PolarBlock:
        """The capsule's polar block."""
        return CapsulePolar(atom, start, 4, self.proportion)


@dataclass(frozen=True)
class Capsule:
    """Every point within ``radius_m`` of the segment from ``start_m`` to ``end_m`` (m)."""

    start_m: np.ndarray
    end_m: np.ndarray
    radius_m: float

    def canonical(self, name: str) -> CanonicalPV:
        """Lower to one capsule atom about the segment's midpoint."""
        p0, p1 = np.asarray(self.start_m, float), np.asarray(self.end_m, float)
        r = float(self.radius_m)
        if not (np.isfinite(r) and r > 0.0):
            raise ShapeError(f"radius_m must be finite and > 0, got {r}")
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        if not length > 1e-9 * max(r, 1.0):
            raise ShapeError("start_m and end_m coincide: a capsule of no length is a ball")
        u = axis / length
        helper = np.eye(3)[int(np.argmin(np.abs(u)))]
        e1 = np.cross(u, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        H = np.vstack([u, e1, e2]) / r
        a = length / 2.0
        return CanonicalPV(name, "capsule", (p0 + p1) / 2.0, (CapsuleAtom(H, a / r),),
                           radius_m=a + r, top_above_center_m=a * abs(float(u[2])) + r)
