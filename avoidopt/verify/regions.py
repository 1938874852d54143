"""The verifier's own description of prohibited volumes, as convex sets.

A :class:`Region` is a convex set given by a reference point and parts, conditions on the
offset ``d = p - ref(t)`` from it (``ref(t) = ref + velocity (t - t_ref_s)`` for a moving
PV), one class per kind in :mod:`avoidopt.verify.parts`: :class:`NormPart`
``||M d||_q <= 1`` and :class:`HalfPart` ``A d <= b`` (rows of unit length).

Regions are built either from a record's canonical atoms (:func:`from_record`) or, without
trusting the record at all, from the scenario's own PV descriptions (:func:`from_scenario`):
hemispheres, balls, ellipsoids, boxes, polytopes, cylinders, prisms and imported footprints,
with this module's own rotations, hulls and centres. Nothing here comes from
``avoidopt.shapes`` or the optimiser.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from avoidopt.verify.parts import SPEC_PARTS, HalfPart, NormPart, Part, from_atom


@dataclass(frozen=True)
class Placed:
    """A prism of a footprint import, as the loader placed it.

    Attributes:
        imp: Index of the import in the scenario's ``footprints``.
        feature: Index of the feature in its FeatureCollection.
        footprint_xy: The prism's corners (n x 2, m, local coordinates).
        base_m: Its base above ground (m).
        top_m: Its roof above ground (m).
    """

    imp: int
    feature: int
    footprint_xy: np.ndarray
    base_m: float = float("nan")
    top_m: float = float("nan")


@dataclass(frozen=True)
class Region:
    """A convex PV for the verifier.

    Attributes:
        name: PV name.
        ref: Reference point (3,), m, where it is at time ``t_ref_s``.
        parts: Conditions on the offset from the reference point
            (:class:`~avoidopt.verify.parts.Part`).
        velocity: Velocity (3,), m/s.
        t_ref_s: Scene time (s) at which the reference point is at ``ref``.
        radius_m: Radius (m) of a ball about ``ref`` holding the set (inf if unbounded).
        placed: For a prism of a footprint import, where the loader placed it
            (:class:`Placed`), which :mod:`~avoidopt.verify.placement` checks.
    """

    name: str
    ref: np.ndarray
    parts: tuple[Part, ...]
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t_ref_s: float = 0.0
    radius_m: float = float("inf")
    placed: Placed | None = None

    def offsets(self, p: np.ndarray, t_s: np.ndarray | float) -> np.ndarray:
        """Offsets (..., 3) of positions ``p`` at scene times ``t_s`` from the moving ref."""
        t = np.asarray(t_s, float)[..., None] - self.t_ref_s
        return np.asarray(p, float) - (self.ref + t * self.velocity)

    def signature(self) -> tuple:
        """The structure of the constraints (each part's kind, order and row count)."""
        return tuple(part.signature() for part in self.parts)

    def excess(self, d: np.ndarray) -> np.ndarray:
        """Largest part excess (each a lower bound on the distance to its set), per offset, m.

        Positive: a lower bound on the distance to the set. Negative: the offset is inside
        and at least that far (m) from the boundary.
        """
        d = np.asarray(d, float)
        return np.max([part.excess(d) for part in self.parts], axis=0)

    def segment_bound(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A lower bound (m) on the distance from the region to each segment ``[a_k, b_k]``.

        The region lies in each of its parts: the largest of their segment bounds
        (:meth:`~avoidopt.verify.parts.Part.separation`). ``-inf`` where none gives one.
        """
        a = np.atleast_2d(np.asarray(a, float))
        b = np.atleast_2d(np.asarray(b, float))
        best = np.full(len(a), -np.inf)
        for part in self.parts:
            best = np.maximum(best, part.separation(a, b))
        return best

    def depth_bound(self, d: np.ndarray) -> np.ndarray:
        """An upper bound (m) on the depth of inside offsets ``d`` (n, 3), exact for a polytope.

        At least the distance from each offset to the region's boundary. The complement
        of an intersection is the union of the parts' complements, so the depth is the
        smallest part depth (:meth:`~avoidopt.verify.parts.Part.depth`). Outside points
        give 0 or less. Concave on the region (each part's depth is).
        """
        d = np.atleast_2d(np.asarray(d, float))
        return np.min([part.depth(d) for part in self.parts], axis=0)


def _unit_rows(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(A, axis=1)
    return A / n[:, None], b / n


def _rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """Body-to-world rotation: yaw about z, then pitch about y, then roll about x."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    Rz = np.array([[np.cos(y), -np.sin(y), 0.0], [np.sin(y), np.cos(y), 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[np.cos(p), 0.0, np.sin(p)], [0.0, 1.0, 0.0], [-np.sin(p), 0.0, np.cos(p)]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(r), -np.sin(r)], [0.0, np.sin(r), np.cos(r)]])
    return Rz @ Ry @ Rx


def _polytope(A: np.ndarray, b: np.ndarray, ref: np.ndarray, name: str, **kw: Any) -> Region:
    """Region ``A p <= b`` (world) about an interior point ``ref``."""
    A, b = _unit_rows(np.asarray(A, float), np.asarray(b, float))
    parts: tuple[Part, ...] = (HalfPart(A, b - A @ ref),)
    return Region(name, ref, parts, radius_m=_radius(parts), **kw)


def _chebyshev(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    A, b = _unit_rows(np.asarray(A, float), np.asarray(b, float))
    res = linprog([0, 0, 0, -1.0], A_ub=np.hstack([A, np.ones((len(A), 1))]), b_ub=b,
                  bounds=[(None, None)] * 3 + [(0, 1e9)], method="highs")
    return res.x[:3]


def _hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Halfspaces ``A p <= b`` of the convex hull of ``points``."""
    eq = ConvexHull(points).equations
    return eq[:, :-1], -eq[:, -1]


def from_spec(spec: Any, name: str) -> Region:
    """A region from one PV description of a scenario (a ``prohibited_volumes`` entry)."""
    kind = spec.kind
    v = np.asarray(spec.velocity_mps, float)
    if kind in SPEC_PARTS:  # a kind whose parts read its fields themselves
        ref, parts = SPEC_PARTS[kind](spec)
        return Region(name, ref, tuple(parts), velocity=v, radius_m=_radius(tuple(parts)))
    if kind == "hemisphere":
        c = np.asarray(spec.center_m, float)
        return Region(name, c, (NormPart(2.0, np.eye(3) / spec.radius_m),
                                HalfPart(np.array([[0.0, 0.0, -1.0]]), np.zeros(1))),
                      velocity=v, radius_m=float(spec.radius_m))
    if kind in ("ball", "ellipsoid"):
        c = np.asarray(spec.center_m, float)
        if kind == "ellipsoid":
            radii, q = np.asarray(spec.semi_axes_m, float), 2.0
        else:
            radii = (np.full(3, spec.radius_m) if spec.radii_m is None
                     else np.asarray(spec.radii_m, float))
            q = np.inf if spec.p == "inf" else float(spec.p)
        R = _rotation(spec.yaw_deg, spec.pitch_deg, spec.roll_deg)
        bound = float(radii.max() if q <= 2 else np.linalg.norm(radii))
        return Region(name, c, (NormPart(q, np.diag(1.0 / radii) @ R.T),), velocity=v,
                      radius_m=bound)
    if kind == "box":
        c = np.asarray(spec.center_m, float)
        half = np.asarray(spec.size_m, float) / 2.0
        R = _rotation(spec.yaw_deg, spec.pitch_deg, spec.roll_deg)
        return Region(name, c, (NormPart(np.inf, np.diag(1.0 / half) @ R.T),), velocity=v,
                      radius_m=float(np.linalg.norm(half)))
    if kind == "cylinder":
        x, y = spec.center_xy_m
        disc = NormPart(2.0, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]) / spec.radius_m)
        ref = np.array([x, y, spec.base_z_m], float)
        if spec.height_m is None:
            return Region(name, ref, (disc,), velocity=v)
        half_h = spec.height_m / 2.0  # about the mid-height point: -h/2 <= d_z <= h/2
        slab = HalfPart(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]), np.array([half_h, half_h]))
        ref = ref + [0.0, 0.0, half_h]
        return Region(name, ref, (disc, slab), velocity=v,
                      radius_m=float(np.hypot(spec.radius_m, spec.height_m / 2.0)))
    if kind == "prism":
        return prism(name, np.asarray(spec.footprint_xy_m, float), spec.base_z_m,
                     spec.height_m, velocity=v)
    if kind == "polytope":
        R = _rotation(spec.yaw_deg, spec.pitch_deg, spec.roll_deg)
        if spec.vertices_m is not None:
            V = np.asarray(spec.vertices_m, float)
            V = V.mean(axis=0) + (V - V.mean(axis=0)) @ R.T
            A, b = _hull(V)
            return _polytope(A, b, V.mean(axis=0), name, velocity=v)
        A, b = np.asarray(spec.A, float), np.asarray(spec.b, float)
        A, b = _unit_rows(A, b)
        c = _chebyshev(A, b) if spec.center_m is None else np.asarray(spec.center_m, float)
        # rotated about c: p = c + R (p_body - c), so A R^T (p - c) <= b - A c
        return _polytope(A @ R.T, b - A @ c + A @ R.T @ c, c, name, velocity=v)
    raise ValueError(f"unknown PV kind {kind!r}")


def prism(name: str, footprint_xy: np.ndarray, base_z_m: float, height_m: float,
          velocity: np.ndarray | None = None, placed: Placed | None = None) -> Region:
    """A convex footprint (n x 2, m) extruded from ``base_z_m`` by ``height_m``."""
    eq = ConvexHull(footprint_xy).equations
    A = np.vstack([np.column_stack([eq[:, :2], np.zeros(len(eq))]),
                   [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    b = np.concatenate([-eq[:, 2], [base_z_m + height_m, -base_z_m]])
    ref = np.array([*footprint_xy.mean(axis=0), base_z_m + height_m / 2.0])
    return _polytope(A, b, ref, name, velocity=np.zeros(3) if velocity is None else velocity,
                     placed=placed)


def from_record(pv: dict[str, Any], t0_s: float = 0.0) -> Region:
    """A region from a record's PV entry (its canonical atoms about its centre at ``t0_s``).

    Raises:
        ValueError: An atom no part reads (:func:`~avoidopt.verify.parts.from_atom`).
    """
    parts = [from_atom(atom) for atom in pv["atoms"]]
    c = np.asarray(pv["center"], float)
    return Region(pv["name"], c, tuple(parts), np.asarray(pv.get("velocity", [0, 0, 0]), float),
                  t0_s, _radius(tuple(parts)))


RADIUS_RTOL = 1e-9
"""Relative widening of a bounding ball's radius: exact radii (a box's corners, a
cylinder's rim) stay bounds after rounding."""


def _radius(parts: tuple[Part, ...]) -> float:
    """Radius (m) of a ball about the reference point holding the intersection (or inf).

    Each part bounds it on its own (:meth:`~avoidopt.verify.parts.Part.radius`: a
    polytope by its vertices, a full-rank norm atom by its order), and norm parts
    together by :func:`_stacked_radius`.
    """
    best = float("inf")
    norms = [(p.q, p.M) for p in parts if isinstance(p, NormPart)]
    if len(norms) > 1:  # rank-deficient atoms whose rows together have full rank
        best = _stacked_radius(norms)
    for part in parts:
        best = min(best, part.radius())
    return best * (1.0 + RADIUS_RTOL)  # rounding: an exact radius is held outside


def _stacked_radius(norms: list[tuple[float, np.ndarray]]) -> float:
    """Radius (m) from norm atoms together: ``|d| <= sqrt(sum_k c_k^2) / sigma_min(M)``.

    ``M`` stacks the atoms' rows; in the set ``||H_k d||_q <= 1``, so ``||H_k d||_2 <= c_k``
    with ``c_k = 1`` for q <= 2 and ``sqrt(rows_k)`` above (a finite cylinder: a disc and a
    slab, neither bounded alone). Inf when the stacked rows leave a direction free.
    Atoms whose row spaces are orthogonal (a cylinder's disc and slab) split ``d`` into
    orthogonal parts, each within its atom's own radius in its subspace
    (``||pinv(H_k)||_2`` times the unit q-ball's largest Euclidean norm): the root of
    their sum of squares, a cylinder's ``hypot(r, h / 2)``, is used when smaller.
    """
    M = np.vstack([H for _, H in norms])
    sigma = np.linalg.svd(M, compute_uv=False)
    if len(sigma) < 3 or sigma[-1] <= 1e-12 * sigma[0]:
        return float("inf")
    c2 = sum(1.0 if float(q) <= 2 else float(H.shape[0]) for q, H in norms)
    best = float(np.sqrt(c2) / sigma[-1])
    gram = M @ M.T
    own = np.zeros_like(gram, dtype=bool)
    k = 0
    for _, H in norms:  # the blocks on the diagonal: each atom's rows with its own
        own[k:k + len(H), k:k + len(H)] = True
        k += len(H)
    if np.all(np.abs(gram[~own]) <= 1e-12 * np.abs(gram).max()):
        parts = [np.linalg.norm(np.linalg.pinv(H), 2)
                 * (1.0 if float(q) <= 2 else len(H) ** (0.5 - 1.0 / float(q)))
                 for q, H in norms]
        best = min(best, float(np.sqrt(np.sum(np.square(parts)))))
    return best


def from_scenario(path: str) -> tuple[list[Region], Any]:
    """Every PV of a scenario file as regions, and the validated scenario.

    The scenario is read by avoidopt's loader (validation and file handling only); the
    regions are built here from its PV descriptions and footprint polygons.
    """
    # the input layer only, not the optimiser; loaded here, as a record needs none of it
    from avoidopt.scenario import load_scenario

    sc = load_scenario(path)
    return regions_of(sc), sc


def regions_of(sc: Any) -> list[Region]:
    """Every PV of a loaded scenario as regions, from its own descriptions and footprints.

    Names follow the loader's one chain: a PV's own name (else ``<kind>-<index>``), then
    each import's buildings named after every name before them, so a shed called like a
    PV is renamed here as it is in the record. The loader's placement of the buildings is
    kept (:attr:`Region.placed`) for :func:`~avoidopt.verify.placement.check_placement`,
    which checks it against the raw file by its own projection.

    Raises:
        ValueError: Two regions with one name (results are reported by name).
    """
    from avoidopt.scenario.footprints import footprint_prisms

    regions = []
    for i, spec in enumerate(sc.prohibited_volumes):
        regions.append(from_spec(spec, spec.name or f"{spec.kind}-{i}"))
    taken = {r.name for r in regions}
    base = Path(sc.source).parent
    for k, imp in enumerate(sc.footprints):
        for name, xy, z0, h, feature in footprint_prisms(imp, base, taken):
            regions.append(prism(name, xy, z0, h, placed=Placed(k, feature, xy, z0, z0 + h)))
    seen: set[str] = set()
    for r in regions:
        if r.name in seen:
            raise ValueError(f"two prohibited volumes named {r.name!r}")
        seen.add(r.name)
    return regions
