"""PV shapes: one class per kind, each lowering itself to the canonical form.

Lengths are in m, angles in rad. Rotations are yaw (about z), pitch (about y), roll
(about x), applied in that order, body to world: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from avoidopt.errors import ShapeError
from avoidopt.shapes.atoms import HalfspaceAtom, InfNormAtom, TwoNormAtom, norm_atom
from avoidopt.shapes.canonical import CanonicalPV
from avoidopt.shapes.polar import support


def rotation(yaw_rad: float = 0.0, pitch_rad: float = 0.0, roll_rad: float = 0.0) -> np.ndarray:
    """Body-to-world rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    # Rz(yaw) @ Ry(pitch) @ Rx(roll), multiplied out (scalars: numpy costs more per call)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _positive(name: str, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if not np.isfinite(values).all() or (values <= 0).any():
        raise ShapeError(f"{name} must be finite and > 0, got {values.tolist()}")
    return values


@dataclass(frozen=True)
class NormBall:
    """Scaled, rotated p-norm ball ``||diag(1/radii) R^T (p - c)||_p <= 1`` (ellipsoid for p=2).

    Attributes:
        center_m: Centre (3,), m.
        radii_m: Semi-axes along the body axes (3,), m.
        p: Norm order: 1, 2, inf or any p > 1.
        rotation: Body-to-world rotation (3, 3).
        kind: Name recorded for the shape.
    """

    center_m: np.ndarray
    radii_m: np.ndarray
    p: float = 2.0
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    kind: str = "norm_ball"

    def canonical(self, name: str) -> CanonicalPV:
        """Lower to one norm atom."""
        radii = _positive("radii_m", self.radii_m)
        if not self.p >= 1:
            raise ShapeError(f"norm order p must be >= 1, got {self.p}")
        H = np.diag(1.0 / radii) @ np.asarray(self.rotation).T
        # the unit p-ball lies in the unit 2-ball for p <= 2 and in the unit box otherwise
        radius = float(radii.max() if self.p <= 2 else np.linalg.norm(radii))
        return CanonicalPV(name, self.kind, self.center_m, (norm_atom(self.p, H),),
                           radius_m=radius)


@dataclass(frozen=True)
class Box:
    """Rotated box of full edge lengths ``size_m`` about ``center_m`` (an inf-norm atom)."""

    center_m: np.ndarray
    size_m: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def canonical(self, name: str) -> CanonicalPV:
        """Lower to one inf-norm atom."""
        half = _positive("size_m", self.size_m) / 2.0
        R = np.asarray(self.rotation)
        H = np.diag(1.0 / half) @ R.T
        return CanonicalPV(name, "box", self.center_m, (InfNormAtom(H),),
                           radius_m=float(np.linalg.norm(half)),
                           top_above_center_m=float(np.abs(R[2]) @ half))


@dataclass(frozen=True)
class Cylinder:
    """Vertical circular cylinder; infinite when ``height_m`` is None.

    Attributes:
        center_xy_m: Axis position (2,), m.
        radius_m: Radius, m.
        base_z_m: Altitude of the bottom face (finite cylinder), m.
        height_m: Height above the base (m), or None for infinite height.
    """

    center_xy_m: np.ndarray
    radius_m: float
    base_z_m: float = 0.0
    height_m: float | None = None

    def canonical(self, name: str) -> CanonicalPV:
        """Lower to a disc atom (2-norm, 2x3) and, if finite, a slab atom (inf-norm on z)."""
        r = float(_positive("radius_m", np.array([self.radius_m]))[0])
        disc = TwoNormAtom(np.array([[1.0 / r, 0, 0], [0, 1.0 / r, 0]]))
        x, y = np.asarray(self.center_xy_m, dtype=float)
        if self.height_m is None:
            return CanonicalPV(name, "cylinder", np.array([x, y, self.base_z_m]), (disc,))
        h = float(_positive("height_m", np.array([self.height_m]))[0])
        slab = InfNormAtom(np.array([[0.0, 0.0, 2.0 / h]]))
        center = np.array([x, y, self.base_z_m + h / 2.0])
        return CanonicalPV(name, "finite_cylinder", center, (disc, slab),
                           radius_m=float(np.hypot(r, h / 2.0)))


def chebyshev_center(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius (m) of the largest ball in ``A p <= b`` (radius <= 0: no interior)."""
    # SciPy on first use: reading a scenario imports none of it
    from scipy.optimize import linprog

    norms = np.linalg.norm(A, axis=1)
    c = np.array([0, 0, 0, -1.0])
    res = linprog(c, A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                  bounds=[(None, None)] * 3 + [(0, 1e9)], method="highs")
    if res.status != 0:
        raise ShapeError(f"polytope A p <= b has no interior ({res.message})")
    return res.x[:3], float(res.x[3])


MIN_INRADIUS_M = 1e-3
"""Smallest radius (m) of a ball inside a polytope given by vertices: thinner is an error."""


HULL_RTOL = 1e-9
"""A footprint corner Qhull leaves off the 2-D hull but within this share of the
footprint's extent (plus the coordinates' own rounding) of its boundary is on it:
collinear to rounding (a T-junction of a rotated footprint's split sits 1e-13 m inside
its piece's edge), covered by the edge through its neighbours. Deeper in, it is a dent."""


def _refuse_inner(V: np.ndarray, hull: Any) -> None:
    """Raise when a corner of ``V`` (n x 2, m) lies inside its Qhull ``hull`` beyond rounding.

    Qhull drops a corner on an edge, or one ``1e-13`` m inside it; its depth is its
    distance to the nearest edge line (``hull.equations``: unit outward normals).
    """
    if len(hull.vertices) == len(V):  # every vertex on the hull (the common case)
        return
    off = np.setdiff1d(np.arange(len(V)), hull.vertices)
    eq = hull.equations
    depth = -(V[off] @ eq[:, :-1].T + eq[:, -1]).max(axis=1)
    tol = (HULL_RTOL * float(np.ptp(V, axis=0).max())
           + 16.0 * np.finfo(float).eps * float(np.abs(V).max()))
    inner = off[depth > tol]
    if inner.size:
        worst = float(depth.max())
        raise ShapeError(f"vertex set is not convex: vertices {inner.tolist()} lie inside "
                         f"the hull (up to {worst:.3g} m deep)")


@dataclass(frozen=True)
class Polytope:
    """Convex polytope ``A p <= b`` (m) with an interior centre; build with the constructors."""

    A: np.ndarray
    b: np.ndarray
    center_m: np.ndarray
    kind: str = "polytope"
    radius_m: float | None = None
    top_m: float | None = None
    """Altitude (m) of the highest vertex, where known (from vertices, unrotated)."""

    @classmethod
    def from_halfspaces(cls, A, b, center_m=None, rotation=None) -> Polytope:
        """Polytope ``A p <= b``, optionally rotated about its centre.

        Args:
            A: Row normals (rows x 3).
            b: Offsets (rows,), m.
            center_m: Interior point; the Chebyshev centre when omitted.
            rotation: Body-to-world rotation applied about the centre.
        """
        A = np.atleast_2d(np.asarray(A, dtype=float))
        b = np.asarray(b, dtype=float).reshape(-1)
        if A.shape[1] != 3 or A.shape[0] != b.shape[0] or A.shape[0] < 4:
            raise ShapeError(f"A must be (rows x 3) with rows >= 4 matching b, got A {A.shape}, "
                             f"b {b.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise ShapeError("A and b must be finite")
        norms = np.linalg.norm(A, axis=1)
        tiny = np.flatnonzero(norms <= 1e-9 * norms.max())
        if tiny.size:
            raise ShapeError(f"A has (nearly) zero rows {tiny.tolist()}")
        A, b = A / norms[:, None], b / norms  # unit normals: b is then a distance in m
        if center_m is None:
            center_m, radius = chebyshev_center(A, b)
            if radius <= 1e-9 * max(1.0, float(np.abs(b).max())):
                raise ShapeError("polytope A p <= b has an empty interior")
        center_m = np.asarray(center_m, dtype=float).reshape(3)
        slack = b - A @ center_m
        if np.any(slack <= 0):
            rows = np.flatnonzero(slack <= 0).tolist()
            raise ShapeError(f"centre {center_m.tolist()} is not interior "
                             f"(rows {rows} of A p <= b)")
        if rotation is not None:
            # p_world = c + R (p_body - c)  =>  A R^T (p - c) <= b - A c
            A = A @ np.asarray(rotation).T
            b = slack + A @ center_m
        return cls(A, b, center_m)

    @classmethod
    def from_vertices(cls, vertices_m, rotation=None, kind: str = "polytope") -> Polytope:
        """Convex hull of ``vertices_m`` (n x 3, m); every vertex must be on the hull."""
        # SciPy on first use: reading a scenario imports none of it
        from scipy.spatial import ConvexHull, QhullError

        V = np.asarray(vertices_m, dtype=float)
        if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] < 4:
            raise ShapeError(f"vertices must be (n >= 4) x 3, got shape {V.shape}")
        if not np.all(np.isfinite(V)):
            raise ShapeError("vertices must be finite")
        try:
            hull = ConvexHull(V)
        except QhullError as exc:
            raise ShapeError("vertices are degenerate (coplanar or collinear): no 3-D hull") \
                from exc
        inner = sorted(set(range(len(V))) - set(hull.vertices.tolist()))
        if inner:
            raise ShapeError(f"vertex set is not convex: vertices {inner} lie inside the hull")
        center = V[hull.vertices].mean(axis=0)
        A = hull.equations[:, :3]
        b = -hull.equations[:, 3]
        # merge duplicate facet planes (Qhull triangulates faces)
        keys = np.round(np.hstack([A, b[:, None]]), 9)
        _, first = np.unique(keys, axis=0, return_index=True)
        first = np.sort(first)
        radius = float(np.linalg.norm(V - center, axis=1).max())
        _, inradius = chebyshev_center(A[first], b[first])
        if inradius < max(MIN_INRADIUS_M, 1e-6 * radius):  # a sliver: gauges lose precision
            raise ShapeError(f"vertices are nearly coplanar: the largest ball inside the hull "
                             f"has radius {inradius:.3g} m")
        poly = cls.from_halfspaces(A[first], b[first], center, rotation)
        top = float(V[:, 2].max()) if rotation is None else None
        return cls(poly.A, poly.b, poly.center_m, kind, radius, top)

    @classmethod
    def extruded(cls, footprint_xy_m, base_z_m: float, height_m: float) -> Polytope:
        """Prism of a convex footprint (n x 2, m) between ``base_z_m`` and base + ``height_m``.

        Built in the plane: the footprint's edges are the side faces, the base and roof the
        other two. Its centre is the vertices' mean (as :meth:`from_vertices` takes it); the
        sliver test reads the depth of that centre (a lower bound of the inradius) and solves
        the Chebyshev program only when the bound is short. A corner on an edge to within
        :data:`HULL_RTOL` (collinear, as a rotated footprint's T-junction is) is covered
        by that edge; one deeper inside makes the footprint non-convex, an error.
        """
        from scipy.spatial import ConvexHull, QhullError

        F = np.asarray(footprint_xy_m, dtype=float)
        h = float(_positive("height_m", np.array([height_m]))[0])
        if F.ndim != 2 or F.shape[1] != 2 or F.shape[0] < 3:
            raise ShapeError(f"footprint must be (n >= 3) x 2, got shape {F.shape}")
        if not (np.all(np.isfinite(F)) and np.isfinite(base_z_m)):
            raise ShapeError("footprint and base must be finite")
        try:
            hull = ConvexHull(F)
        except QhullError as exc:
            raise ShapeError("footprint is degenerate (collinear): no 2-D hull") from exc
        _refuse_inner(F, hull)
        side = hull.equations  # unit outward normals n with n.p + e <= 0 inside
        # merge edges that are one line to rounding (Qhull keeps a vertex 1e-11 m off a
        # straight edge), as from_vertices merges its duplicate facet planes
        seen: set[tuple[float, ...]] = set()
        first = [k for k, row in enumerate(map(tuple, np.round(side, 9).tolist()))
                 if not (row in seen or seen.add(row))]  # a handful of rows: no np.unique
        side = side[first]
        A = np.zeros((len(side) + 2, 3))
        A[:-2, :2] = side[:, :2]
        A[-2, 2], A[-1, 2] = 1.0, -1.0
        b = np.concatenate([-side[:, 2], [base_z_m + h, -base_z_m]])
        center = np.append(F[hull.vertices].mean(axis=0), base_z_m + h / 2.0)
        corners = F[hull.vertices] - center[:2]
        radius = float(np.hypot(np.linalg.norm(corners, axis=1).max(), h / 2.0))
        depth = float(np.min(b - A @ center))  # the ball about the centre this deep is inside
        floor = max(MIN_INRADIUS_M, 1e-6 * radius)
        if depth < floor:
            _, inradius = chebyshev_center(A, b)
            if inradius < floor:  # a sliver: gauges lose precision
                raise ShapeError(f"vertices are nearly coplanar: the largest ball inside the "
                                 f"hull has radius {inradius:.3g} m")
        return cls(A, b, center, "prism", radius, base_z_m + h)

    def canonical(self, name: str) -> CanonicalPV:
        """Lower to one halfspace block ``H (p - c) <= 1``."""
        H = self.A / (self.b - self.A @ self.center_m)[:, None]
        top = float("inf") if self.top_m is None else self.top_m - float(self.center_m[2])
        pv = CanonicalPV(name, self.kind, self.center_m, (HalfspaceAtom(H),),
                         top_above_center_m=top)
        if self.radius_m is not None:
            return replace(pv, radius_m=self.radius_m)
        # half-diagonal of the bounding box from six support values
        try:
            ext = [max(support(pv, e), support(pv, -e)) for e in np.eye(3)]
        except RuntimeError as exc:  # the LP of a numerically degenerate polytope
            raise ShapeError(f"polytope is numerically degenerate ({exc})") from None
        return replace(pv, radius_m=float(np.linalg.norm(ext)))
