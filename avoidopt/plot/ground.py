"""Terrain in the figures: the raster's surface, not thousands of cells.

A record over terrain lists the cells near its plan as PVs (``terrain/...``). Drawn as
polytopes they are a red mass; drawn here from the scenario's raster (found through the
record's ``scenario.source``), the ground is a shaded surface in the 3-D view, filled
contours in the plan view and the section under the path in the profile.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.scenario.terrain import PREFIX

GROUND = "#8c6d46"
"""Colour of the ground's section in the profile."""
MOST = 60
"""Most grid lines a side drawn in the 3-D view (the raster is subsampled to it)."""


def is_terrain(pv: dict[str, Any]) -> bool:
    """A terrain cell, tile or strip (named by :mod:`avoidopt.scenario.terrain`)."""
    return str(pv.get("name", "")).startswith(PREFIX)


def grid_of(record: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """Cell centres (rows, cols, 2) and heights of the record's scenario's raster, or None.

    None when the record has no terrain, or its scenario or raster cannot be read.
    """
    summary = record.get("pv_summary") or {}
    if not (any(is_terrain(pv) for pv in record.get("prohibited_volumes", []))
            or summary.get("terrain_cells")):
        return None
    source = Path(str((record.get("scenario") or {}).get("source", "")))
    try:
        import yaml

        from avoidopt.scenario.terrain import TerrainError, TerrainImport, read_grid

        spec = TerrainImport.model_validate(yaml.safe_load(source.read_text())["terrain"])
        grid = read_grid(spec, source.parent)
    except (OSError, KeyError, TypeError, ValueError, TerrainError):
        return None
    return grid.xy_m, grid.h_m


def _window(xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice]:
    """The rows and columns of the grid whose centres fall in the view (plus one)."""
    inside = ((xy[..., 0] >= lo[0]) & (xy[..., 0] <= hi[0])
              & (xy[..., 1] >= lo[1]) & (xy[..., 1] <= hi[1]))
    rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
    if not rows.size:
        return slice(0, 0), slice(0, 0)
    return (slice(max(rows[0] - 1, 0), rows[-1] + 2), slice(max(cols[0] - 1, 0), cols[-1] + 2))


def heights_under(xy: np.ndarray, h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The surface's height (m) under ``points`` (n, 2): linear over the centres' triangles."""
    from scipy.interpolate import LinearNDInterpolator

    lo, hi = points.min(axis=0) - 200.0, points.max(axis=0) + 200.0
    rs, cs = _window(xy, lo, hi)
    sub_xy, sub_h = xy[rs, cs].reshape(-1, 2), h[rs, cs].ravel()
    if len(sub_h) < 3:
        return np.full(len(points), np.nan)
    return LinearNDInterpolator(sub_xy, sub_h)(points)


def draw_ground(ax3, plan, profile, grid: tuple[np.ndarray, np.ndarray], lo: np.ndarray,
                hi: np.ndarray, track: np.ndarray, u: np.ndarray) -> None:
    """The surface in the 3-D and plan views, its section under ``track`` in the profile.

    ``track``: points (n, 3) along the path, ``u`` their distance flown (m).
    """
    xy, h = grid
    rs, cs = _window(xy, lo, hi)
    X, Y, Z = xy[rs, cs, 0], xy[rs, cs, 1], h[rs, cs]
    if Z.size >= 4:
        step = max(1, int(np.ceil(max(Z.shape) / MOST)))
        ax3.plot_surface(X[::step, ::step], Y[::step, ::step], Z[::step, ::step],
                         cmap="terrain", alpha=0.55, linewidth=0, antialiased=False)
        filled = plan.contourf(X, Y, Z, levels=12, cmap="terrain", alpha=0.6)
        plan.contour(X, Y, Z, levels=filled.levels, colors="0.35", linewidths=0.3)
    ground = heights_under(xy, h, track[:, :2])
    profile.fill_between(u, np.minimum(np.nanmin(ground, initial=lo[2]), lo[2]), ground,
                         color=GROUND, alpha=0.5, lw=0, label="ground under the path")
