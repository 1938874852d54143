"""The terrain part of a certificate: the plan against the raw raster, read here.

The raster is read with rasterio and placed on the plane with pyproj by this module alone
(it shares no code with :mod:`avoidopt.scenario.terrain`, which builds the model's cells).
The ground is everything under the bilinear interpolation of the cell centres; beyond the
raster, under ``outside.height_m`` when the scenario gives it, else under the raster's
highest height (an assumption the part states: ``outside_assumed``).

For each piece checked (every chord between nodes, less the true path's deviation from
it, and the terminal ray over the raster's box to where it clears every height it can
meet; a descending ray fails), the distance to the ground over each quad of centres is
bounded below in closed form:
``max(d_xy, z_low - h_max)``, with ``d_xy`` the planar distance from the piece to the
quad's circumscribed circle, ``z_low`` the piece's lowest point and ``h_max`` the quad's
highest corner. Where that bound falls short of the clearance, the exact distance from the
piece to the quad's hull (its four corners and the same corners far below; the hull holds
the ground over the quad) is a cvxpy program. Both are lower bounds of the distance to
the ground, so a pass is a proof. The ground beyond the edge is bounded the same way:
no nearer than the edge in the plane, nor than the outside height below the piece.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

RAY_STEP_M = 50.0
"""Length (m) of the pieces the terminal ray is checked in."""


def _read(spec: Any, base_dir: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres on the plane (rows, cols, 2) and heights (rows, cols; NaN: no data)."""
    import rasterio
    from pyproj import CRS, Transformer

    path = Path(spec.file)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    with rasterio.open(path) as src:
        z = src.read(1, masked=True).astype(float).filled(np.nan)
        aff, crs = src.transform, src.crs
    rows, cols = z.shape
    jj, ii = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    # the affine map of pixel (col + 1/2, row + 1/2), written out
    u = aff.a * (jj + 0.5) + aff.b * (ii + 0.5) + aff.c
    v = aff.d * (jj + 0.5) + aff.e * (ii + 0.5) + aff.f
    if spec.coordinates == "local":
        ox, oy = spec.origin_m or (0.0, 0.0)
        x, y = u - ox, v - oy
    else:
        lon0, lat0 = spec.origin_lonlat
        plane = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +datum=WGS84 "
                               "+units=m +no_defs")
        source = "EPSG:4326" if spec.coordinates == "lonlat" else (spec.crs or crs)
        x, y = Transformer.from_crs(source, plane, always_xy=True).transform(u, v)
    return np.stack([np.asarray(x), np.asarray(y)], axis=-1), z


def _quads(xy: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
    corners = [np.s_[:-1, :-1], np.s_[:-1, 1:], np.s_[1:, 1:], np.s_[1:, :-1]]
    q_xy = np.stack([xy[s] for s in corners], axis=2).reshape(-1, 4, 2)
    q_z = np.stack([z[s] for s in corners], axis=2).reshape(-1, 4)
    mid = q_xy.mean(axis=1)
    circ = np.linalg.norm(q_xy - mid[:, None, :], axis=2).max(axis=1)
    return {"xy": q_xy, "z": q_z, "mid": mid, "circ": circ, "top": q_z.max(axis=1)}


def _seg_point_2d(a: np.ndarray, b: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Planar distances from segment ``a``-``b`` (2,) to points (n, 2)."""
    e = b - a
    ee = float(e @ e)
    s = np.zeros(len(pts)) if ee == 0.0 else np.clip((pts - a) @ e / ee, 0.0, 1.0)
    return np.linalg.norm(a + s[:, None] * e - pts, axis=1)


class _Exact:
    """Distance from a segment to the hull of eight points: one cvxpy program, reused."""

    def __init__(self) -> None:
        import cvxpy as cp

        self.a, self.b = cp.Parameter(3), cp.Parameter(3)
        self.V = cp.Parameter((8, 3))
        s, lam = cp.Variable(), cp.Variable(8, nonneg=True)
        gap = self.a + s * (self.b - self.a) - self.V.T @ lam
        self.prob = cp.Problem(cp.Minimize(cp.norm(gap, 2)),
                               [cp.sum(lam) == 1, s >= 0, s <= 1])

    def __call__(self, a: np.ndarray, b: np.ndarray, V: np.ndarray) -> float:
        self.a.value, self.b.value, self.V.value = a, b, V
        self.prob.solve(solver="CLARABEL")
        return float(self.prob.value) if self.prob.status == "optimal" else 0.0


def _ray_span(at: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """How far along the unit direction ``u`` from ``at`` the ray leaves a box for good.

    The box is ``lo``-``hi`` in x and y; 0 when the ray never meets it.
    """
    t_lo, t_hi = 0.0, np.inf
    for k in range(2):
        if abs(u[k]) < 1e-15:
            if not lo[k] <= at[k] <= hi[k]:
                return 0.0
            continue
        a, b = sorted(((lo[k] - at[k]) / u[k], (hi[k] - at[k]) / u[k]))
        t_lo, t_hi = max(t_lo, a), min(t_hi, b)
    return float(t_hi) if t_hi >= t_lo else 0.0


def check(spec: Any, base_dir: Path | None, p: np.ndarray, deviation_m: np.ndarray,
          v_N: np.ndarray, margin_m: float, tol_m: float) -> dict[str, Any]:
    """The plan's nodes ``p`` (n, 3), chords and terminal ray ``v_N`` against the ground.

    ``deviation_m`` (n - 1,): the true path's largest distance from each chord.
    ``margin_m``: the terrain's clearance (the section's ``clearance_m``, else the plan's).
    A distance within ``tol_m`` of 0 (touching or inside the ground) fails whatever the
    margin.
    """
    p, v_N = np.asarray(p, float), np.asarray(v_N, float)
    deviation_m = np.asarray(deviation_m, float)
    xy, z = _read(spec, base_dir)
    if spec.clearance_m is not None:
        margin_m = max(margin_m, float(spec.clearance_m))
    # beyond the raster: the scenario's outside height, else the raster's highest (assumed)
    assumed = spec.outside is None
    outside = float(np.nanmax(z)) if assumed else float(spec.outside.height_m)
    out = {"clearance_m": margin_m, "outside_m": outside, "outside_assumed": assumed,
           "cells": int((z.shape[0] - 1) * (z.shape[1] - 1))}
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v_N))
            and np.all(np.isfinite(deviation_m))):
        return {**out, "min_m": -np.inf, "path_m": -np.inf, "ray_m": -np.inf,
                "where": "the record's numbers", "programs": 0, "passed": False,
                "reason": "a node, the terminal velocity or a deviation is not finite"}
    q = _quads(xy, z)
    from shapely import LineString, Point, Polygon, prepared

    ring = np.vstack([xy[0, :], xy[1:, -1], xy[-1, -2::-1], xy[-2:0:-1, 0]])
    cover = Polygon(ring)  # the ground the quads cover
    over, edge = prepared.prep(cover), cover.exterior
    base = min(float(np.nanmin(z)), float(p[:, 2].min()), outside) - margin_m - 1000.0
    from scipy.spatial import cKDTree

    tree = cKDTree(q["mid"])
    reach = float(q["circ"].max())
    exact = _Exact()
    programs = 0

    def piece(a: np.ndarray, b: np.ndarray, slack: float = 0.0) -> float:
        """A lower bound of the piece's distance to the ground.

        Exact where it is within the margin plus ``slack`` (the deviation the caller
        takes off).
        """
        nonlocal programs
        need = margin_m + slack
        half = 0.5 * float(np.linalg.norm(b[:2] - a[:2]))
        line = LineString([a[:2], b[:2]]) if half > 0 else Point(a[:2])
        low = min(a[2], b[2])
        # the ground beyond the edge: no nearer than the edge in the plane, nor than its
        # height below the piece
        d = max(float(edge.distance(line)) if over.covers(line) else 0.0, low - outside)
        idx = np.asarray(tree.query_ball_point(0.5 * (a[:2] + b[:2]),
                                               half + need + reach + 1.0), int)
        if idx.size:
            if np.isnan(q["top"][idx]).any():
                return -np.inf  # no data near the path
            dxy = np.maximum(0.0, _seg_point_2d(a[:2], b[:2], q["mid"][idx]) - q["circ"][idx])
            bound = np.maximum(dxy, low - q["top"][idx])
            for j in np.flatnonzero(bound < need):  # short: the exact distance
                k = idx[j]
                V = np.vstack([np.column_stack([q["xy"][k], q["z"][k]]),
                               np.column_stack([q["xy"][k], np.full(4, base)])])
                programs += 1
                bound[j] = max(float(bound[j]), exact(a, b, V))
            d = min(d, float(bound.min()))
        return d

    chords = np.array([piece(p[i], p[i + 1], float(deviation_m[i]))
                       for i in range(len(p) - 1)])
    path = chords - deviation_m
    ray = np.inf
    top = max(float(np.nanmax(z)), outside)
    speed = float(np.linalg.norm(v_N))
    if speed > 0.0 and v_N[2] < 0.0:
        ray = -np.inf  # a descending ray meets any ground, the outside's at the latest
    elif speed > 0.0:
        u = v_N / speed
        flat = xy.reshape(-1, 2)
        span = _ray_span(p[-1], u, flat.min(axis=0) - margin_m, flat.max(axis=0) + margin_m)
        at, walked = p[-1].copy(), 0.0
        while walked < span and at[2] < top + margin_m:  # over the raster, piece by piece
            step = min(RAY_STEP_M, span - walked)
            nxt = at + step * u
            ray = min(ray, piece(at, nxt))
            at, walked = nxt, walked + step
        if at[2] < outside + margin_m:  # past the raster for good: only the outside ground
            ray = min(ray, at[2] - outside)
    k = int(np.argmin(path)) if len(path) else 0
    worst = min(float(path[k]) if len(path) else np.inf, ray)
    return {**out, "min_m": worst, "path_m": float(path.min(initial=np.inf)),
            "ray_m": float(ray),
            "where": "terminal ray" if ray < (path[k] if len(path) else np.inf) else
            f"interval {k}", "programs": programs,
            "passed": bool(worst >= margin_m - tol_m and worst > tol_m)}


def check_record(spec: Any, base_dir: Path | None, record: dict[str, Any],
                 deviation_m: np.ndarray, margin_m: float, tol_m: float) -> dict[str, Any]:
    """:func:`check` of a result record's nodes and terminal ray."""
    tr = record["trajectory"]
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]]).astype(float)
    g, c, V = (float(tr[k][-1]) for k in ("gamma", "chi", "V"))
    v_N = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    return check(spec, base_dir, p, np.asarray(deviation_m, float), v_N, margin_m, tol_m)
