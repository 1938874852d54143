"""Where the buildings of a footprint import are: the verifier's own reading of the file.

The loader projects footprints onto its tangent plane by its own formula
(:mod:`avoidopt.scenario.footprints`). A mistake there (a longitude not wrapped at the
antimeridian, a datum skipped) moves every building, and regions built from the loader's
prisms agree with it. Here each import's raw GeoJSON is read again and projected by pyproj
instead: ``lonlat`` from WGS84 and ``crs`` straight from its CRS onto the azimuthal
equidistant projection at ``origin_lonlat`` (``+proj=aeqd``, WGS84: distances and bearings
from the origin exact); ``local`` as written. Each prism the loader made of a feature is
then held to that feature's outline:

* every corner of the prism lies on the outline (a shifted, scaled or turned building has
  corners off it: the one farthest along a shift is off by the shift);
* every vertex of a valid outline lies in the feature's prisms (none is dropped or shrunk;
  a self-intersecting outline, which the loader repairs, is held to the first only);

to :func:`tolerance_m`. Every feature must have prisms. The loader is used for file
names only (:func:`~avoidopt.scenario.footprints.geojson_path`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.verify.regions import Region

PLACEMENT_TOL_M = 1.0
"""Disagreement (m) allowed anywhere between the loader's corners and the verifier's outline."""
PLACEMENT_RTOL = 1e-4
"""Further disagreement allowed per metre from the origin (m/m): 0.1 m a kilometre out, for
rounding and the scale of a ``crs`` import's datum shift (both routes take pyproj's)."""
EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius (m), for the flat-earth term of :func:`tolerance_m`."""


def tolerance_m(d_m: np.ndarray | float, lat0_deg: float | None) -> np.ndarray:
    """Disagreement (m) allowed at ``d_m`` metres from the origin.

    ``1 m + 1e-4 d``, plus, for a projected import (``lat0_deg`` given),
    ``d^2 (1 + |tan lat0|) / R``: the loader's tangent plane takes meridians and parallels
    for straight lines, which a true projection does not (a parallel curves away from
    the east axis by ``d^2 tan(lat0) / (2 R)``). Measured against the ``aeqd`` here, the
    loader's corners are off by at most half that term from 0 to 80 deg of latitude and
    0.5 to 100 km out (0.62 of it at 89 deg, 30 km out): 0.11 m at 1 km from a London
    origin, 1.0 m at 3 km, 11 m at 10 km; 0.08 m at 1 km at Manhattan's 40.7 deg, 7 mm at
    Buea's 4 deg. A building 30 m off is caught within 9 km of a London origin.
    """
    d = np.asarray(d_m, float)
    tol = PLACEMENT_TOL_M + PLACEMENT_RTOL * d
    if lat0_deg is not None:
        tol = tol + d * d * (1.0 + abs(math.tan(math.radians(lat0_deg)))) / EARTH_RADIUS_M
    return tol


def _features(imp: Any, base_dir: Path) -> list[Any]:
    """The raw features of an import (its inline ``geojson`` or its file)."""
    from avoidopt.scenario.footprints import geojson_path  # file names only

    data = imp.geojson if imp.geojson is not None else json.loads(
        geojson_path(imp.file, base_dir).read_text(encoding="utf-8"))
    features = data.get("features") if isinstance(data, dict) else None
    if not isinstance(features, list):
        raise ValueError("not a GeoJSON FeatureCollection")
    return features


def _rings(feature: Any) -> list[list[np.ndarray]]:
    """A feature's polygons, each its rings (n x 2, as written), from the raw GeoJSON."""
    geom = feature.get("geometry") if isinstance(feature, dict) else None
    kind = geom.get("type") if isinstance(geom, dict) else None
    if kind not in ("Polygon", "MultiPolygon"):
        raise ValueError(f"geometry {kind!r} is no Polygon or MultiPolygon")
    polys = [geom["coordinates"]] if kind == "Polygon" else geom["coordinates"]
    return [[np.array([pos[:2] for pos in ring], float).reshape(-1, 2) for ring in poly]
            for poly in polys]


def _projection(imp: Any) -> tuple[Any, float | None]:
    """``(project, lat0)``: raw coordinates (n x 2) to local metres, and the origin's latitude.

    ``lat0`` is None for ``local`` coordinates, taken as written.
    """
    if imp.coordinates == "local":
        return (lambda xy: xy), None
    from pyproj import CRS, Transformer

    lon0, lat0 = (float(v) for v in imp.origin_lonlat)
    plane = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +datum=WGS84 "
                           "+units=m +no_defs")
    source = "EPSG:4326" if imp.coordinates == "lonlat" else imp.crs
    to_plane = Transformer.from_crs(source, plane, always_xy=True)
    return (lambda xy: np.column_stack(to_plane.transform(xy[:, 0], xy[:, 1]))), lat0


def _outlines(features: list[Any], wanted: list[int], project: Any
              ) -> tuple[list[list[list[np.ndarray]]], list[int]]:
    """The wanted features' polygons projected (one pyproj call), and those unreadable."""
    raw, bad = {}, []
    for f in wanted:
        try:
            raw[f] = _rings(features[f])
        except (ValueError, TypeError, KeyError, IndexError):
            bad.append(f)
    rings = [r for f in raw for poly in raw[f] for r in poly]
    flat = project(np.concatenate(rings)) if rings else np.zeros((0, 2))
    it = iter(np.split(flat, np.cumsum([len(r) for r in rings])[:-1]) if rings else [])
    return [[[next(it) for _ in poly] for poly in raw[f]] if f in raw else []
            for f in wanted], bad


def _disagreement(outline: list[list[np.ndarray]], prisms: list[np.ndarray]) -> float:
    """Largest distance (m) of a prism corner from the outline, or of a vertex from the prisms.

    The second only for a valid outline (see the module). Inf for an outline without a
    ring or with a vertex pyproj could not project.
    """
    import shapely

    rings = [r for poly in outline for r in poly if len(r) >= 2]
    if not rings or not all(np.all(np.isfinite(r)) for r in rings):
        return float("inf")
    edges = shapely.multilinestrings([shapely.linestrings(r) for r in rings])
    corners = shapely.points(np.concatenate(prisms))
    worst = float(shapely.distance(edges, corners).max())
    try:
        polys = shapely.multipolygons([shapely.polygons(p[0], holes=p[1:]) for p in outline])
    except (ValueError, shapely.errors.GEOSException):
        return worst
    if polys.is_valid:
        pieces = shapely.geometrycollections([shapely.polygons(xy) for xy in prisms])
        vertices = shapely.points(np.concatenate(rings))
        worst = max(worst, float(shapely.distance(pieces, vertices).max()))
    return worst


def _check_import(k: int, imp: Any, base_dir: Path, regions: list[Region]) -> dict[str, Any]:
    """The placement of one import's prisms (``regions``: those of import ``k``)."""
    by_feature: dict[int, list[Region]] = {}
    for r in regions:
        by_feature.setdefault(r.placed.feature, []).append(r)
    out: dict[str, Any] = {"import": k, "file": imp.file, "coordinates": imp.coordinates,
                           "prisms": len(regions)}
    try:
        features = _features(imp, base_dir)
        project, lat0 = _projection(imp)
    except Exception as exc:  # noqa: BLE001 -- any failure to read or project is a verdict
        return {**out, "reason": f"{type(exc).__name__}: {exc}", "misplaced": {},
                "passed": False}
    wanted = sorted(f for f in by_feature if 0 <= f < len(features))
    outlines, unreadable = _outlines(features, wanted, project)
    misplaced: dict[str, dict[str, float]] = {}
    worst = 0.0
    for f, outline in zip(wanted, outlines, strict=True):
        if f in unreadable:
            continue
        reach = max((float(np.hypot(*r.T).max()) for p in outline for r in p), default=0.0)
        off = _disagreement(outline, [r.placed.footprint_xy for r in by_feature[f]])
        tol = float(tolerance_m(reach, lat0))
        worst = max(worst, off)
        if not off <= tol:
            for r in by_feature[f]:
                misplaced[r.name] = {"feature": f, "off_m": off, "tolerance_m": tol}
    unplaced = sorted(set(range(len(features))) - set(by_feature))
    stray = sorted(f for f in by_feature if not 0 <= f < len(features))
    return {**out, "features": len(features), "worst_m": worst,
            "misplaced": misplaced, "unplaced_features": unplaced,
            "unreadable_features": unreadable + stray,
            "passed": not misplaced and not unplaced and not unreadable and not stray}


def check_placement(sc: Any, regions: list[Region]) -> dict[str, Any]:
    """Every footprint prism among ``regions`` held to its raw feature (see the module).

    Returns:
        ``{"imports": [...], "misplaced": [names], "passed": bool}``: per import the
        worst disagreement (m) and the prisms beyond :func:`tolerance_m` with theirs.
    """
    base_dir = Path(sc.source).parent
    imports = []
    for k, imp in enumerate(sc.footprints):
        own = [r for r in regions if r.placed is not None and r.placed.imp == k]
        imports.append(_check_import(k, imp, base_dir, own))
    names = [n for i in imports for n in i["misplaced"]]
    return {"projection": "pyproj aeqd at origin_lonlat (WGS84)",
            "tolerance": "1 m + 1e-4 d + d^2 (1 + |tan lat0|) / R, d from the origin",
            "imports": imports, "misplaced": names,
            "passed": all(i["passed"] for i in imports)}
