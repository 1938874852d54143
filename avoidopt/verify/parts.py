"""The verifier's parts of a convex region: one class per kind of condition on an offset.

A region (:class:`~avoidopt.verify.regions.Region`) is the intersection of its parts, each
a convex condition on the offset ``d`` (m) from the region's reference point:

* :class:`NormPart` ``||M d||_q <= 1`` (any order q >= 1, inf included);
* :class:`HalfPart` ``A d <= b`` (rows of unit length, ``b >= 0``: the point is in the set);
* :class:`CapsulePart` every offset within ``r`` of the segment ``[-a u, a u]``.

Each part answers for itself what the certificate asks of a region: its gauge, a lower
bound on the distance (:meth:`Part.excess`), an upper bound on the depth inside
(:meth:`Part.depth`), a bound for a whole segment (:meth:`Part.separation`), a bounding
radius, and its cvxpy constraints (:meth:`Part.conic`, with the data as parameters, so
one compiled program serves every part of the same :meth:`Part.signature`).

A record's atoms become parts through :func:`from_atom`, which knows the record's atom
names (:data:`ATOM_PARTS`, extended with :func:`register_atom`) and refuses any other.
Nothing here comes from ``avoidopt.shapes`` or the optimiser.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avoidopt.verify.geometry import (
    DIRECTIONS,
    EXIT_MAX_M,
    GAP_ROUNDING,
    atom_radius,
    norm_q,
    segment_gap,
)

__all__ = ["ATOM_PARTS", "SPEC_PARTS", "CapsulePart", "HalfPart", "NormPart", "Part",
           "from_atom", "norm_q", "register_atom"]


class Part(ABC):
    """One convex condition on offsets ``d`` (..., 3), m, from a region's reference point."""

    @abstractmethod
    def signature(self) -> tuple:
        """What a compiled conic program bakes in: the kind, orders and row counts."""

    @abstractmethod
    def gauge(self, d: np.ndarray) -> np.ndarray:
        """The part's gauge of offsets ``d`` (..., 3): at most 1 inside, positively homogeneous."""

    @abstractmethod
    def excess(self, d: np.ndarray) -> np.ndarray:
        """A lower bound (m) on the distance from each offset to the part's set.

        Negative inside: the offset is at least that far from the boundary.
        """

    @abstractmethod
    def depth(self, d: np.ndarray) -> np.ndarray:
        """An upper bound (m) on the distance from inside offsets ``d`` (n, 3) to the boundary.

        Concave on the set; outside offsets give ``-excess`` (0 or less).
        """

    def separation(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A lower bound (m) on the distance from each segment ``[a_k, b_k]`` to the set.

        ``-inf``: the part gives none (the default).
        """
        return np.full(len(a), -np.inf)

    def radius(self) -> float:
        """Radius (m) of a ball about 0 holding the part's set on its own (inf: unbounded)."""
        return float("inf")

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, b)`` with unit rows, the part's set ``A d <= b``, for the closed forms.

        None for a part the closed forms treat as curved (the default).
        """
        return None

    @abstractmethod
    def conic(self, d: Any, n: int) -> tuple[list, tuple]:
        """The cvxpy constraints that every row of ``d`` (n x 3 variable) is in the set.

        Returns the constraints and the cvxpy parameters they hold, which :meth:`fill`
        sets from this part's data (a program built for one part serves another of the
        same signature).
        """

    @abstractmethod
    def fill(self, params: tuple, n: int) -> None:
        """Set the parameters of :meth:`conic` to this part's data."""

    @abstractmethod
    def constraints(self, d: Any) -> list:
        """The cvxpy constraints that one offset ``d`` (a 3-vector expression) is in the set."""


@dataclass(frozen=True, eq=False)
class NormPart(Part):
    """``||M d||_q <= 1``.

    Attributes:
        q: Order of the norm (>= 1, inf included).
        M: Shape matrix (rows x 3), 1/m.
    """

    q: float
    M: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", float(self.q))
        object.__setattr__(self, "M", np.asarray(self.M, float))

    def signature(self) -> tuple:
        """``("norm", q, rows)``."""
        return ("norm", self.q, self.M.shape[0])

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """``||M d||_q``."""
        return norm_q(np.asarray(d, float) @ self.M.T, self.q)

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge: ``||M||_2`` times the q-norm's bound."""
        r = self.M.shape[0]
        return float(np.linalg.norm(self.M, 2)) * (r ** (1.0 / self.q - 0.5) if self.q < 2 else 1.0)

    def excess(self, d: np.ndarray) -> np.ndarray:
        """``(gauge - 1) / L``."""
        return (self.gauge(d) - 1.0) / self.lipschitz

    def depth(self, d: np.ndarray) -> np.ndarray:
        """The exit distance along the gradient and :data:`DIRECTIONS`, the smallest."""
        d = np.atleast_2d(np.asarray(d, float))
        inside = self.gauge(d) <= 1.0
        best = np.zeros(len(d))
        if inside.any():
            di = d[inside]
            grad = (di @ self.M.T) @ self.M  # the 2-norm's gradient direction (any q: a direction)
            gn = np.linalg.norm(grad, axis=1, keepdims=True)
            gdir = np.where(gn > 0, grad / np.where(gn > 0, gn, 1.0), DIRECTIONS[0])
            exits = self._exit(di[:, None, :], DIRECTIONS[None, :, :])
            own = self._exit(di, gdir)
            best[inside] = np.minimum(exits.min(axis=1), own)
        return np.where(inside, best, -self.excess(d))

    def _exit(self, d: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Distance (m) from inside offsets ``d`` along unit directions ``u`` to the boundary.

        ``d`` and ``u`` are (..., 3) and broadcast together. ``||M (d + t u)||_q`` is
        convex in t and below 1 at t = 0, so the exit is its one root beyond 0 (bisection
        to 1e-9 of the bracket); inf where it lies beyond :data:`EXIT_MAX_M`.
        """
        def g(t: np.ndarray) -> np.ndarray:
            return norm_q((d + t[..., None] * u) @ self.M.T, self.q)

        lo = np.zeros(np.broadcast_shapes(d.shape, u.shape)[:-1])
        hi = np.full_like(lo, EXIT_MAX_M)
        far = g(hi) <= 1.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            out = g(mid) > 1.0
            hi, lo = np.where(out, mid, hi), np.where(out, lo, mid)
        return np.where(far, np.inf, hi)

    def radius(self) -> float:
        """A full-rank atom's radius (:func:`atom_radius`); inf otherwise."""
        if self.M.shape == (3, 3) and abs(np.linalg.det(self.M)) > 1e-300:
            return atom_radius(self.q, np.linalg.inv(self.M))
        return float("inf")

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray] | None:
        """An inf-norm part's rows ``+-M_i d <= 1`` (unit); None for any other order."""
        if self.q != np.inf:
            return None
        n = np.linalg.norm(self.M, axis=1)
        U = self.M / n[:, None]
        return np.vstack([U, -U]), np.concatenate([1.0 / n, 1.0 / n])

    def conic(self, d: Any, n: int) -> tuple[list, tuple]:
        """``||P d_i||_q <= 1`` for each row (a p-norm row by row)."""
        import cvxpy as cp

        P = cp.Parameter(self.M.shape)
        hd = d @ P.T
        if self.q in (1.0, 2.0, np.inf):
            return [cp.norm(hd, self.q, axis=1) <= 1], (P,)
        return [cp.pnorm(hd[i], self.q) <= 1 for i in range(n)], (P,)

    def fill(self, params: tuple, n: int) -> None:
        """``P = M``."""
        params[0].value = self.M

    def constraints(self, d: Any) -> list:
        """``||M d||_q <= 1``."""
        import cvxpy as cp

        return [cp.norm(self.M @ d, self.q) <= 1]


@dataclass(frozen=True, eq=False)
class HalfPart(Part):
    """``A d <= b``, rows of unit length, ``b >= 0``.

    Attributes:
        A: Unit normals (rows x 3).
        b: Offsets (rows,), m: each row's distance from the reference point.
        scaled: The rows as a record gives them, ``H = A / b`` (its gauge
            ``max(0, max H d)`` is computed from them as written); default ``A / b``
            when every ``b > 0`` (the gauge needs the reference point inside).
    """

    A: np.ndarray
    b: np.ndarray
    scaled: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", np.atleast_2d(np.asarray(self.A, float)))
        object.__setattr__(self, "b", np.asarray(self.b, float).reshape(-1))
        if self.scaled is None and np.all(self.b > 0.0):
            object.__setattr__(self, "scaled", self.A / self.b[:, None])

    @classmethod
    def unit(cls, A: np.ndarray, b: np.ndarray) -> HalfPart:
        """The part ``A d <= b`` with its rows scaled to unit length."""
        A, b = np.asarray(A, float), np.asarray(b, float)
        n = np.linalg.norm(A, axis=1)
        return cls(A / n[:, None], b / n)

    def signature(self) -> tuple:
        """``("half", None, rows)``."""
        return ("half", None, self.A.shape[0])

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """``max(0, max_r (H d)_r)``, ``H = A / b``.

        Raises:
            ValueError: The reference point is on the boundary (a ``b`` is 0): no gauge.
        """
        if self.scaled is None:
            raise ValueError("a halfspace part through its reference point has no gauge")
        return np.maximum((np.asarray(d, float) @ self.scaled.T).max(axis=-1), 0.0)

    def excess(self, d: np.ndarray) -> np.ndarray:
        """The largest row excess ``max_r (A d - b)_r`` (unit rows: a distance bound)."""
        return (np.asarray(d, float) @ self.A.T - self.b).max(axis=-1)

    def depth(self, d: np.ndarray) -> np.ndarray:
        """The smallest row slack (exact for a polytope)."""
        return (self.b - np.atleast_2d(np.asarray(d, float)) @ self.A.T).min(axis=-1)

    def separation(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A segment both of whose ends are ``h`` beyond one row is ``h`` away (affine)."""
        n = np.linalg.norm(self.A, axis=1)  # unit already; not taken on trust
        both = np.minimum(a @ self.A.T - self.b, b @ self.A.T - self.b) / n  # (n, rows)
        return both.max(axis=1)

    def radius(self) -> float:
        """The farthest vertex of the polytope (inf if unbounded).

        Where Qhull cannot intersect the halfspaces (a thin polytope: a terrain tile of
        150 m x 1.5 km at the raster's edge), the corner of its bounding box, from six
        linear programs: farther than any vertex, so still a bounding radius.
        """
        from scipy.spatial import HalfspaceIntersection

        try:
            hs = HalfspaceIntersection(np.hstack([self.A, -self.b[:, None]]), np.zeros(3))
        except Exception:  # noqa: BLE001 -- degenerate for Qhull: the box's corner
            return self._box_corner()
        if not np.all(np.isfinite(hs.intersections)):
            return float("inf")
        return float(np.linalg.norm(hs.intersections, axis=1).max())

    def _box_corner(self) -> float:
        """The norm of the farthest corner of the polytope's bounding box (inf if unbounded)."""
        from scipy.optimize import linprog

        reach = np.zeros(3)
        for axis in range(3):
            for sign in (1.0, -1.0):
                c = np.zeros(3)
                c[axis] = -sign
                res = linprog(c, A_ub=self.A, b_ub=self.b, bounds=[(None, None)] * 3,
                              method="highs")
                if res.status != 0:  # unbounded (or no point: nothing to bound)
                    return float("inf")
                reach[axis] = max(reach[axis], abs(float(res.fun)))
        return float(np.linalg.norm(reach))

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)``."""
        return self.A, self.b

    def conic(self, d: Any, n: int) -> tuple[list, tuple]:
        """``d P^T <= B`` (B: b on every row)."""
        import cvxpy as cp

        P, B = cp.Parameter(self.A.shape), cp.Parameter((n, self.A.shape[0]))
        return [d @ P.T <= B], (P, B)

    def fill(self, params: tuple, n: int) -> None:
        """``P = A``, every row of ``B`` = b."""
        params[0].value = self.A
        params[1].value = np.tile(self.b, (n, 1))

    def constraints(self, d: Any) -> list:
        """``A d <= b``."""
        return [self.A @ d <= self.b]


@dataclass(frozen=True, eq=False)
class CapsulePart(Part):
    """Every offset within ``r`` of the axis segment from ``-a u`` to ``a u``.

    Attributes:
        u: Unit axis (3,).
        a: Half-length (m).
        r: Radius (m).
    """

    u: np.ndarray
    a: float
    r: float

    def __post_init__(self) -> None:
        u = np.asarray(self.u, float).reshape(3)
        object.__setattr__(self, "u", u / np.linalg.norm(u))
        object.__setattr__(self, "a", float(self.a))
        object.__setattr__(self, "r", float(self.r))

    def signature(self) -> tuple:
        """``("capsule", None, 1)``."""
        return ("capsule", None, 1)

    def _axis_gap(self, d: np.ndarray, a: float | np.ndarray) -> np.ndarray:
        """Distance (m) from offsets ``d`` (..., 3) to the axis segment of half-length ``a``."""
        along = np.clip(d @ self.u, -a, a)
        return np.linalg.norm(d - along[..., None] * self.u, axis=-1)

    def gauge(self, d: np.ndarray) -> np.ndarray:
        """The smallest ``lam`` with ``d`` within ``lam r`` of the axis scaled by ``lam``.

        Found by bisection (the condition holds from the gauge on; at ``|d| / r`` always),
        to 2^-64 of ``|d| / r``: not the optimiser's closed form.
        """
        d = np.asarray(d, float)
        lo = np.zeros(d.shape[:-1])
        hi = np.linalg.norm(d, axis=-1) / self.r
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            inside = self._axis_gap(d, mid * self.a) <= mid * self.r
            hi, lo = np.where(inside, mid, hi), np.where(inside, lo, mid)
        return hi

    def excess(self, d: np.ndarray) -> np.ndarray:
        """The exact signed distance: the gap to the axis less the radius."""
        return self._axis_gap(np.asarray(d, float), self.a) - self.r

    def depth(self, d: np.ndarray) -> np.ndarray:
        """The exact depth, ``r`` less the gap to the axis."""
        return self.r - self._axis_gap(np.atleast_2d(np.asarray(d, float)), self.a)

    def separation(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The distance from each segment to the capsule (segment to axis, less r).

        Less :data:`GAP_ROUNDING` of the lengths involved: a segment nearly parallel to the
        axis meets it at an ill-conditioned point (1.1e-6 m off on a 10 km segment at
        9e-7 rad), and a lower bound must not be above the distance by its rounding.
        """
        a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
        scale = np.maximum(np.abs(a).max(axis=1), np.abs(b).max(axis=1)) + self.a + self.r
        return (segment_gap(a, b, -self.a * self.u, self.a * self.u) - self.r
                - GAP_ROUNDING * scale)

    def radius(self) -> float:
        """``a + r``."""
        return self.a + self.r

    def conic(self, d: Any, n: int) -> tuple[list, tuple]:
        """``|d_i - s_i U| <= R``, ``|s_i| <= A`` (a point on the axis per row)."""
        import cvxpy as cp

        s = cp.Variable(n)
        U, A, R = cp.Parameter(3), cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
        on_axis = cp.reshape(s, (n, 1), order="C") @ cp.reshape(U, (1, 3), order="C")
        return [cp.norm(d - on_axis, 2, axis=1) <= R, cp.abs(s) <= A], (U, A, R)

    def fill(self, params: tuple, n: int) -> None:
        """``U = u``, ``A = a``, ``R = r``."""
        params[0].value, params[1].value, params[2].value = self.u, self.a, self.r

    def constraints(self, d: Any) -> list:
        """``|d - s u| <= r`` for some ``|s| <= a``."""
        import cvxpy as cp

        s = cp.Variable()
        return [cp.norm(d - s * self.u) <= self.r, cp.abs(s) <= self.a]


def _norm_part(name: str, H: np.ndarray, params: dict[str, Any]) -> Part:
    q = np.inf if name == "inf" else float(name)
    if not q >= 1.0:
        raise ValueError(f"atom norm {name!r}: an order below 1 is no norm")
    return NormPart(q, H)


def _half_part(name: str, H: np.ndarray, params: dict[str, Any]) -> Part:
    n = np.linalg.norm(H, axis=1)
    return HalfPart(H / n[:, None], 1.0 / n, scaled=H)


def _capsule_part(name: str, H: np.ndarray, params: dict[str, Any]) -> Part:
    """A record's capsule: ``H`` rows the axis and two normals over the radius."""
    n = np.linalg.norm(H, axis=1) if H.ndim == 2 else np.zeros(1)
    if (H.shape != (3, 3) or not np.all(np.isfinite(H)) or not np.all(n > 0.0)
            or not np.isfinite(1.0 / n[0])):
        raise ValueError("a capsule atom's H must be 3 x 3, finite, with nonzero rows")
    U = H / n[:, None]  # unit rows: the test does not underflow with H's scale
    if not (np.allclose(U @ U.T, np.eye(3), rtol=0.0, atol=1e-9)
            and np.allclose(n, n[0], rtol=1e-9, atol=0.0)):
        raise ValueError("a capsule atom's H must be 3 x 3 with orthogonal rows of one length")
    k = float(params.get("proportion", np.nan))
    if not (np.isfinite(k) and k >= 0.0):
        raise ValueError(f"a capsule atom needs its proportion (>= 0), got {k!r}")
    r = 1.0 / n[0]
    return CapsulePart(H[0] * r, k * r, r)


ATOM_PARTS: dict[str, Callable[[str, np.ndarray, dict[str, Any]], Part]] = {
    "capsule": _capsule_part,
    "halfspace": _half_part,
    "1": _norm_part,
    "2": _norm_part,
    "inf": _norm_part,
}
"""A record atom's ``norm`` name -> the part it is (a number names a p-norm of that order)."""


def _capsule_spec(spec: Any) -> tuple[np.ndarray, list[Part]]:
    p0, p1 = np.asarray(spec.start_m, float), np.asarray(spec.end_m, float)
    axis = p1 - p0
    return (p0 + p1) / 2.0, [CapsulePart(axis, np.linalg.norm(axis) / 2.0, spec.radius_m)]


SPEC_PARTS: dict[str, Callable[[Any], tuple[np.ndarray, list[Part]]]] = {
    "capsule": _capsule_spec,
}
"""A scenario PV kind -> its reference point and parts, read from the PV's own fields
(the kinds :func:`~avoidopt.verify.regions.from_spec` does not spell out itself)."""


def register_atom(name: str) -> Callable:
    """Decorator: the function ``(name, H, params) -> Part`` reads record atoms ``name``."""
    def put(fn: Callable[[str, np.ndarray, dict[str, Any]], Part]) -> Callable:
        if name in ATOM_PARTS:
            raise ValueError(f"record atom {name!r} is already read by {ATOM_PARTS[name]}")
        ATOM_PARTS[name] = fn
        return fn
    return put


def from_atom(atom: dict[str, Any]) -> Part:
    """The part a record atom ``{"norm": ..., "H": ..., "params": {...}}`` describes.

    Raises:
        ValueError: An atom name no part reads.
    """
    name = str(atom["norm"])
    H = np.asarray(atom["H"], float)
    read = ATOM_PARTS.get(name)
    if read is None:
        try:
            float(name)
        except ValueError:
            raise ValueError(f"unknown atom norm {name!r} (known: "
                             f"{', '.join(sorted(ATOM_PARTS))} or a number)") from None
        read = _norm_part
    return read(name, H, dict(atom.get("params") or {}))
