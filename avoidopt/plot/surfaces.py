"""Surfaces of prohibited volumes for drawing, from their canonical record alone.

Every PV is convex with its centre inside, so its boundary in direction ``d`` from the
centre is at distance ``1 / gauge(c + d)`` (unit ``d``); directions in which the PV is
unbounded (gauge 0) are cut at the box being drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.verify.gauge import pv_gauge


def pv_surface(pv: dict[str, Any], box_lo: np.ndarray, box_hi: np.ndarray, t_s: float = 0.0,
               n_theta: int = 36, n_phi: int = 60) -> tuple[np.ndarray, ...]:
    """Mesh ``(X, Y, Z)`` (n_theta x n_phi) of a recorded PV's boundary, cut at the box.

    Args:
        pv: A PV of ``result.json`` (``center``, ``velocity``, ``atoms``).
        box_lo: Lower corner of the drawn box (m).
        box_hi: Upper corner of the drawn box (m).
        t_s: Time (s) at which a moving PV is drawn.
        n_theta: Polar-angle samples.
        n_phi: Azimuth samples.
    """
    c = np.asarray(pv["center"], float) + t_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    theta = np.linspace(0.0, np.pi, n_theta)
    phi = np.linspace(0.0, 2 * np.pi, n_phi)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    g = pv_gauge(pv, c + d.reshape(-1, 3), t_s).reshape(T.shape)
    with np.errstate(divide="ignore"):
        r = np.where(g > 0, 1.0 / g, np.inf)
    # the largest r that keeps c + r d inside the box, per direction
    lo, hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        to_hi = np.where(d > 0, (hi - c) / d, np.inf)
        to_lo = np.where(d < 0, (lo - c) / d, np.inf)
    r_box = np.maximum(np.min(np.minimum(to_hi, to_lo), axis=-1), 0.0)
    r = np.minimum(r, r_box)
    pts = c + r[..., None] * d
    return pts[..., 0], pts[..., 1], pts[..., 2]


def prism_outline(pv: dict[str, Any], t_s: float = 0.0
                  ) -> tuple[np.ndarray, float, float] | None:
    """``(footprint corners (n x 2), base z, roof z)`` of a recorded vertical prism, else None.

    A prism is one halfspace atom whose rows are vertical walls or horizontal caps; the
    footprint is the intersection of its walls, in order (drawn as it is, not as a blob).
    """
    atoms = pv.get("atoms", [])
    if len(atoms) != 1 or atoms[0].get("norm") != "halfspace":
        return None
    H = np.asarray(atoms[0]["H"], float)
    c = np.asarray(pv["center"], float) + t_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    walls = np.abs(H[:, 2]) <= 1e-12 * np.abs(H).max()
    caps = np.linalg.norm(H[:, :2], axis=1) <= 1e-12 * np.abs(H).max()
    if not np.all(walls | caps) or not caps.any() or walls.sum() < 3:
        return None
    up, down = H[caps & (H[:, 2] > 0), 2], H[caps & (H[:, 2] < 0), 2]
    if not len(up) or not len(down):
        return None
    roof, base = c[2] + 1.0 / up.max(), c[2] + 1.0 / down.min()
    # the wall lines n.(p - c) = 1 in angular order; corners where neighbours meet
    W = H[walls, :2]
    W = W[np.argsort(np.arctan2(W[:, 1], W[:, 0]))]
    corners = []
    for a, b in zip(W, np.roll(W, -1, axis=0), strict=True):
        M = np.vstack([a, b])
        if abs(np.linalg.det(M)) < 1e-15:
            continue
        corners.append(c[:2] + np.linalg.solve(M, np.ones(2)))
    return np.array(corners), float(base), float(roof)


def polytope_faces(pv: dict[str, Any], t_s: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """``(triangles (k, 3, 3), edges (e, 2, 3))`` of a recorded bounded polytope, else None.

    A polytope is one halfspace atom ``H (p - c) <= 1``; its vertices come from the
    halfspaces' intersection, its faces from their hull; an edge is drawn where two
    triangles of different faces meet (not the triangulation's inner diagonals).
    """
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    atoms = pv.get("atoms", [])
    if len(atoms) != 1 or atoms[0].get("norm") != "halfspace":
        return None
    H = np.asarray(atoms[0]["H"], float)
    c = np.asarray(pv["center"], float) + t_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    try:
        verts = HalfspaceIntersection(np.column_stack([H, -np.ones(len(H))]),
                                      np.zeros(3)).intersections
        if not np.all(np.isfinite(verts)):
            return None
        hull = ConvexHull(verts)
    except (QhullError, ValueError):
        return None
    tri = verts[hull.simplices] + c
    planes = np.round(hull.equations, 9)
    edges = []
    for (i, j), faces in _edge_faces(hull.simplices).items():
        if len(faces) == 2 and not np.allclose(planes[faces[0]], planes[faces[1]]):
            edges.append([verts[i] + c, verts[j] + c])
    return tri, np.array(edges).reshape(-1, 2, 3)


def _edge_faces(simplices: np.ndarray) -> dict[tuple[int, int], list[int]]:
    out: dict[tuple[int, int], list[int]] = {}
    for f, (a, b, cc) in enumerate(simplices):
        for e in ((a, b), (b, cc), (a, cc)):
            out.setdefault((int(min(e)), int(max(e))), []).append(f)
    return out
