"""Terrain from an elevation raster: the cells near the flight as convex PVs.

The surface is the bilinear interpolation of the raster's cell centres (heights in metres
above the raster's datum, the scenario's ``z``). Between four neighbouring centres it is a
bilinear patch, which lies in the convex hull of its four corners. The hull of those
corners and the same corners :data:`BAND_M` plus the clearance below the lowest of them is
one PV (``terrain/<row>-<col>``), a polytope: four vertical sides
(the quad of centres on the plane), one or two top planes (the upper hull of the corners)
and the base. The model's clearance to a cell is then a distance, at nodes and on chords,
by the same rows as any PV.

Conservatism: the hull's top stands above the patch by at most a quarter of the corners'
twist, ``|h00 + h11 - h01 - h10| / 4`` (m), at the patch's centre
(:func:`twist_m`); a planar cell is exact. A valley of ``k`` cells keeps ``k - 1`` exact
interpolation cells at its floor. With ``clearance_m`` above the scenario's clearance each
cell's sides and top move out by the difference (the face-offset polytope holds the cell
grown by a ball of that radius, so the distance asked holds; at a cell's edges it asks up
to that difference more).

Beyond the reach the terminal ray flies on: there the raster stands as tiles of
:data:`TILE` x :data:`TILE` cells, each the hull of its centres and the same points below
(:func:`hull_tile`), conservative by the tile's concavity.

Only cells that can matter enter the scene: within ``reach_m`` of the initial position (in
the plane) and with a corner higher than ``bounds.z_min_m`` less the clearance and 1 m (the
nodes never fly lower). A reach beyond the raster is an input error unless ``outside``
gives the height there; beyond the raster the ground is then four flat strips of that
height (PVs ``terrain/outside-<side>``), each overlapping the raster by one cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from avoidopt.errors import Problem
from avoidopt.scenario.fields import MAX_LENGTH_M, Frozen, Vec2
from avoidopt.shapes import CanonicalPV, Polytope

BAND_M = 100.0
"""Each cell reaches this far (m), plus the clearance, below its lowest corner: the cells
make a band under the surface with no gap (neighbours share their edges), which no path
from above can cross while it keeps the clearance from every cell."""
PREFIX = "terrain/"
"""Name prefix of every terrain PV."""
TILE = 16
"""Cells a side of the coarse hulls that stand for the raster beyond the reach."""
REACH_SPEED_FACTOR = 1.2
"""Default reach: this times the initial speed times the horizon and the episode's length."""


class Outside(Frozen):
    """What lies beyond the raster's edge."""

    height_m: float = Field(ge=-500.0, le=9000.0)
    """Height (m) of the ground beyond the raster."""


class TerrainImport(Frozen):
    """The ground: an elevation raster GDAL reads (GeoTIFF, ESRI ASCII grid), via rasterio."""

    file: str
    """Raster file, relative to the scenario; band 1 holds heights (m)."""
    coordinates: Literal["local", "lonlat", "crs"] = "local"
    """``local``: the raster's x, y are metres, ``origin_m`` is the scenario's (0, 0);
    ``lonlat``: WGS84 degrees, projected as footprints are (aeqd at ``origin_lonlat``);
    ``crs``: the raster's CRS (or ``crs``), taken by pyproj to that plane."""
    origin_m: Vec2 | None = None
    """Raster coordinate (m) of the scenario's origin (``local``; default (0, 0))."""
    origin_lonlat: Vec2 | None = None
    """Plane origin (deg) for ``lonlat`` and ``crs``."""
    crs: str | None = None
    """The raster's CRS for ``crs`` when the file has none (``EPSG:32616``)."""
    clearance_m: float | None = Field(None, ge=0.0, le=5000.0)
    """Clearance (m) from the surface; default the scenario's. Smaller than the scenario's
    is refused (the model keeps one clearance for every PV)."""
    outside: Outside | None = None
    """The ground beyond the raster; omitted: reaching beyond it is an error."""
    reach_m: float | None = Field(None, gt=0.0, le=MAX_LENGTH_M)
    """Radius (m, in the plane) about the initial position whose cells become PVs;
    default :data:`REACH_SPEED_FACTOR` x V0 x (horizon + episode) + the clearance."""

    @model_validator(mode="after")
    def _origin(self) -> TerrainImport:
        if self.coordinates != "local" and self.origin_lonlat is None:
            raise ValueError(f"coordinates: {self.coordinates} needs origin_lonlat")
        if self.coordinates == "local" and self.origin_lonlat is not None:
            raise ValueError("origin_lonlat is for lonlat and crs coordinates; "
                             "local rasters take origin_m")
        return self


@dataclass(frozen=True)
class Grid:
    """Cell centres on the scenario's plane and their heights.

    Attributes:
        xy_m: (rows, cols, 2) east/north positions (m).
        h_m: (rows, cols) heights (m); NaN where the raster has no data.
    """

    xy_m: np.ndarray
    h_m: np.ndarray


class TerrainError(ValueError):
    """A raster that cannot be used: the message names what is wrong."""


def raster_path(spec: TerrainImport, base_dir: Path | None) -> Path:
    """Where the raster is: a relative ``file`` is from ``base_dir``."""
    path = Path(spec.file)
    return base_dir / path if not path.is_absolute() and base_dir is not None else path


def read_grid(spec: TerrainImport, base_dir: Path | None) -> Grid:
    """Read band 1 of the raster and place its cell centres on the plane.

    Raises:
        TerrainError: Unreadable file, no CRS where one is needed, or an unknown CRS.
    """
    import rasterio
    from rasterio.errors import RasterioError

    path = raster_path(spec, base_dir)
    if not path.is_file():
        raise TerrainError(f"no such raster file: {path}")
    try:
        with rasterio.open(path) as src:
            band = src.read(1, masked=True)
            transform, crs = src.transform, src.crs
    except (RasterioError, OSError) as exc:
        raise TerrainError(f"cannot read raster {path.name}: {exc}") from None
    rows, cols = band.shape
    if rows < 2 or cols < 2:
        raise TerrainError(f"raster {path.name} has {rows} x {cols} cells; at least 2 x 2")
    h = np.ma.filled(band.astype(float), np.nan)
    c, r = (g.ravel() for g in np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5))
    t = transform
    xy = np.column_stack([t.a * c + t.b * r + t.c, t.d * c + t.e * r + t.f])
    if spec.coordinates == "local":
        xy = xy - np.asarray(spec.origin_m or (0.0, 0.0), float)
    else:
        from avoidopt.scenario.coordinates import CoordinateError, to_local

        source = "EPSG:4326" if spec.coordinates == "lonlat" else (spec.crs or crs)
        if source is None:
            raise TerrainError(f"raster {path.name} has no CRS: give terrain.crs")
        try:
            xy = to_local(xy, str(source), spec.origin_lonlat)
        except CoordinateError as exc:
            raise TerrainError(str(exc)) from None
    return Grid(xy.reshape(rows, cols, 2), h)


def twist_m(h: np.ndarray) -> np.ndarray:
    """Height (m) of each cell's hull top above its bilinear patch at the centre."""
    return np.abs(h[:-1, :-1] + h[1:, 1:] - h[:-1, 1:] - h[1:, :-1]) / 4.0


def cell(corners_xy: np.ndarray, corners_h: np.ndarray, base_m: float, grow_m: float = 0.0
         ) -> Polytope:
    """The hull of one quad of centres (4 x 2, in order round it) extruded to ``base_m``.

    ``grow_m`` moves the sides and top out (m): the face-offset polytope.
    """
    P = np.asarray(corners_xy, float)
    h = np.asarray(corners_h, float)
    x, y = P[:, 0], P[:, 1]
    area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))  # the shoelace
    if area2 < 0:  # clockwise: reverse to counter-clockwise
        P, h = P[::-1], h[::-1]
    rows_A, rows_b = [], []
    for k in range(4):
        e = P[(k + 1) % 4] - P[k]
        n = np.array([e[1], -e[0]]) / np.hypot(*e)  # outward for a counter-clockwise quad
        rows_A.append([n[0], n[1], 0.0])
        rows_b.append(float(n @ P[k]) + grow_m)
    # the upper hull: split along the diagonal whose midpoint stands higher
    tris = ((0, 1, 2), (0, 2, 3)) if h[0] + h[2] >= h[1] + h[3] else ((0, 1, 3), (1, 2, 3))
    pts = np.column_stack([P, h])
    for t in tris:
        nrm = np.cross(pts[t[1]] - pts[t[0]], pts[t[2]] - pts[t[0]])
        nrm = nrm / np.linalg.norm(nrm)
        if nrm[2] < 0:
            nrm = -nrm
        if any(np.allclose(nrm, a, atol=1e-12) for a in rows_A[4:]):
            continue  # a planar cell: one top plane
        rows_A.append(list(nrm))
        rows_b.append(float(nrm @ pts[t[0]]) + grow_m)
    rows_A.append([0.0, 0.0, -1.0])
    rows_b.append(-base_m)
    A, b = np.array(rows_A), np.array(rows_b)
    center = np.append(P.mean(axis=0), 0.5 * (base_m + h.min()))
    corners = np.vstack([pts, np.column_stack([P, np.full(4, base_m)])])
    radius = float(np.linalg.norm(corners - center, axis=1).max()) + grow_m * np.sqrt(3.0)
    return Polytope(A, b, center, "polytope", radius, float(h.max()) + grow_m)


def _strips(grid: Grid, disc: tuple[float, float, float], height_m: float, base_m: float,
            grow_m: float) -> list[CanonicalPV]:
    """Four flat strips of ``height_m`` round the raster's box (shrunk by one cell)."""
    xy = grid.xy_m
    step = float(np.max(np.linalg.norm(np.diff(xy, axis=1), axis=2)))
    lo = xy.reshape(-1, 2).min(axis=0) + step
    hi = xy.reshape(-1, 2).max(axis=0) - step
    cx, cy, r = disc
    far = np.array([cx - r, cy - r]) - step, np.array([cx + r, cy + r]) + step
    boxes = {"west": (far[0][0], lo[0], far[0][1], far[1][1]),
             "east": (hi[0], far[1][0], far[0][1], far[1][1]),
             "south": (far[0][0], far[1][0], far[0][1], lo[1]),
             "north": (far[0][0], far[1][0], hi[1], far[1][1])}
    out = []
    for side, (x0, x1, y0, y1) in boxes.items():
        if x1 <= x0 or y1 <= y0:
            continue
        quad = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        out.append(cell(quad, np.full(4, height_m), base_m, grow_m).canonical(
            f"{PREFIX}outside-{side}"))
    return out


def inner_box(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The largest east/north box (m) inside the raster's edge rows and columns of centres.

    A projected raster's edges are not quite straight: the box of all its centres holds
    corners no cell covers.
    """
    edges = [xy[:, 0], xy[:, -1], xy[0, :], xy[-1, :]]
    lo, hi = np.full(2, -np.inf), np.full(2, np.inf)
    for a, b in (edges[:2], edges[2:]):
        k = int(np.argmax(np.abs(a.mean(axis=0) - b.mean(axis=0))))  # the axis they bound
        low, high = (a, b) if a[:, k].mean() < b[:, k].mean() else (b, a)
        lo[k], hi[k] = max(lo[k], low[:, k].max()), min(hi[k], high[:, k].min())
    return lo, hi


def terrain_pvs(spec: TerrainImport, grid: Grid, center_xy_m: np.ndarray, reach_m: float,
                floor_m: float, grow_m: float, clearance_m: float) -> list[CanonicalPV]:
    """The cells within ``reach_m`` of ``center_xy_m`` that can come within the clearance.

    Raises:
        TerrainError: No data within the reach, or a reach beyond the raster with no
            ``outside``.
    """
    xy, h = grid.xy_m, grid.h_m
    mid = 0.25 * (xy[:-1, :-1] + xy[1:, 1:] + xy[:-1, 1:] + xy[1:, :-1])
    half = np.max([np.linalg.norm(xy[a] - mid, axis=-1) for a in
                   (np.s_[:-1, :-1], np.s_[1:, 1:], np.s_[:-1, 1:], np.s_[1:, :-1])], axis=0)
    near = np.linalg.norm(mid - np.asarray(center_xy_m), axis=-1) <= reach_m + half
    for r in range(0, near.shape[0], TILE):  # a tile the reach touches comes in whole
        for c in range(0, near.shape[1], TILE):
            if near[r:r + TILE, c:c + TILE].any():
                near[r:r + TILE, c:c + TILE] = True
    corners = np.stack([h[:-1, :-1], h[:-1, 1:], h[1:, 1:], h[1:, :-1]], axis=-1)
    missing = near & np.isnan(corners).any(axis=-1)
    if missing.any():
        r, c = np.argwhere(missing)[0]
        raise TerrainError(f"no data at raster cell (row {r}, col {c}), within the reach of "
                           f"{reach_m:.0f} m; give a raster with data there")
    box_lo, box_hi = inner_box(xy)
    cx, cy = (float(v) for v in center_xy_m)
    beyond = (cx - reach_m < box_lo[0] or cx + reach_m > box_hi[0]
              or cy - reach_m < box_lo[1] or cy + reach_m > box_hi[1])
    if beyond and spec.outside is None:
        raise TerrainError(f"the reach ({reach_m:.0f} m about the start) goes beyond the "
                           "raster's edge: give terrain.outside.height_m, or a larger raster")
    band = clearance_m + BAND_M
    top = corners.max(axis=-1)  # NaN only where not near: no data near is an error above
    keep = near & (top + clearance_m + 1.0 >= floor_m)
    pvs = []
    for r, c in np.argwhere(keep):
        quad = np.array([xy[r, c], xy[r, c + 1], xy[r + 1, c + 1], xy[r + 1, c]])
        pvs.append(cell(quad, corners[r, c], float(corners[r, c].min()) - band,
                        grow_m).canonical(f"{PREFIX}{r}-{c}"))
    pvs += _tiles(xy, h, near, band, floor_m - clearance_m - 1.0, grow_m)
    if beyond:
        pvs += _strips(grid, (cx, cy, reach_m), spec.outside.height_m,
                       spec.outside.height_m - band, grow_m)
    return pvs


def hull_tile(xy_m: np.ndarray, h_m: np.ndarray, base_m: float, grow_m: float = 0.0
              ) -> Polytope:
    """The hull of a tile's centres (n x 2, heights n) and the same points at ``base_m``.

    It holds the ground over the tile, conservative by the tile's concavity (a valley
    inside the tile is filled to the hull over it). ``grow_m`` as :func:`cell`.
    """
    from scipy.spatial import ConvexHull

    top = np.column_stack([xy_m, h_m])
    pts = np.vstack([top, np.column_stack([xy_m, np.full(len(h_m), base_m)])])
    hull = ConvexHull(pts)
    eq = hull.equations  # unit outward normals n with n.p + e <= 0 inside
    seen: set[tuple[float, ...]] = set()
    first = [k for k, row in enumerate(map(tuple, np.round(eq, 9).tolist()))
             if not (row in seen or seen.add(row))]  # Qhull's triangles of one face: one row
    A, b = eq[first, :3], -eq[first, 3]
    b = b + np.where(A[:, 2] > -1.0 + 1e-9, grow_m, 0.0)  # every face but the base moves out
    corners = pts[hull.vertices]
    center = corners.mean(axis=0)
    radius = float(np.linalg.norm(corners - center, axis=1).max()) + grow_m * np.sqrt(3.0)
    return Polytope(A, b, center, "polytope", radius, float(h_m.max()) + grow_m)


def _tiles(xy: np.ndarray, h: np.ndarray, near: np.ndarray, band_m: float, floor_m: float,
           grow_m: float) -> list[CanonicalPV]:
    """Hulls of :data:`TILE` x :data:`TILE` cells (:func:`hull_tile`), beyond the reach.

    The terminal ray flies on past the reach: these hold the rest of the raster for it.
    """
    from scipy.spatial import QhullError

    rows, cols = near.shape
    out = []
    for r in range(0, rows - 1, TILE):
        for c in range(0, cols - 1, TILE):
            if near[r:r + TILE, c:c + TILE].any():
                continue  # its cells are in the scene
            block = np.s_[r:r + TILE + 1, c:c + TILE + 1]
            heights = h[block].ravel()
            known = np.isfinite(heights)  # a no-data centre is left out of the hull: the
            # certificate fails a path near it, and the rest of the tile still stands
            if known.sum() < 3 or heights[known].max() + grow_m < floor_m:
                continue
            try:
                tile = hull_tile(xy[block].reshape(-1, 2)[known], heights[known],
                                 float(heights[known].min()) - band_m, grow_m)
            except QhullError:  # the known centres on one line: no hull
                continue
            out.append(tile.canonical(f"{PREFIX}tile-{r}-{c}"))
    return out


def import_terrain(spec: TerrainImport, file: str, base_dir: Path | None, x0: np.ndarray,
                   horizon_s: float, scene_clearance_m: float, floor_m: float
                   ) -> tuple[list[CanonicalPV], list[Problem]]:
    """The terrain's PVs for a scenario starting at ``x0`` (state, SI): ``(pvs, problems)``."""
    clearance = scene_clearance_m if spec.clearance_m is None else spec.clearance_m
    if clearance < scene_clearance_m - 1e-9:
        return [], [Problem(file, "terrain.clearance_m", f"{clearance:g} m is below the "
                            f"scenario's clearance ({scene_clearance_m:g} m); the model keeps "
                            "one clearance for every PV")]
    reach = (spec.reach_m if spec.reach_m is not None
             else REACH_SPEED_FACTOR * float(x0[5]) * horizon_s + clearance)
    try:
        grid = read_grid(spec, base_dir)
        pvs = terrain_pvs(spec, grid, np.asarray(x0[:2], float), reach, floor_m,
                          clearance - scene_clearance_m, scene_clearance_m)
    except TerrainError as exc:
        return [], [Problem(file, "terrain.file", str(exc))]
    return pvs, []
