"""Where the buildings of a footprint import are: the verifier's own reading of the file.

The loader projects footprints, splits them into convex pieces and reads their heights
(:mod:`avoidopt.scenario.footprints`). A mistake there (a longitude not wrapped at the
antimeridian, a datum skipped, a piece dropped, a roof misread) moves, shrinks or lowers a
building, and regions built from the loader's prisms agree with it. Here each import's raw
GeoJSON is read again and put on the plane by a route of the verifier's own: geodesic
distance and azimuth from ``origin_lonlat`` on WGS84 (pyproj's ``Geod.inv``: the
azimuthal equidistant projection by its definition, x = s sin az, y = s cos az), from
longitude/latitude as written (``lonlat``) or from the file's CRS taken to WGS84 first
(``crs``); ``local`` as written. The loader's route is one pyproj ``aeqd`` transformer
from the file's CRS; the two agree to 5e-9 m from 1 to 100 km out at latitudes 0 to 85
deg (measured), far inside :func:`tolerance_m`. Each prism the loader made of a feature
is then held to that feature:

* **outline**: every corner of the prism lies on the outline (a shifted, scaled or turned
  building has corners off it: the one farthest along a shift is off by the shift), and
  every vertex of a valid outline lies in the feature's prisms;
* **cover**: the union of the feature's prisms covers its outline (for an invalid one, its
  area by the even-odd rule, the verifier's own repair: a self-crossing ring is all its
  lobes, overlapping parts are joined; :func:`_even_odd`): what is left uncovered,
  shrunk by the tolerance, has no more than :data:`COVER_RTOL` of the outline's area (a
  dropped piece of a split, one part of a MultiPolygon, one lobe of a self-crossing ring);
* **heights**: every prism's base and roof are those the feature's tags give, read by the
  verifier's own parser (:func:`tagged_heights`), to :data:`HEIGHT_TOL_M`; a tag it cannot
  read fails the feature.

Every feature must have prisms, but a point or a line the import's ``skip`` names. The
loader is used for file names only
(:func:`~avoidopt.scenario.footprints.geojson_path`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.verify.regions import Region

PLACEMENT_TOL_M = 0.01
"""Disagreement (m) allowed anywhere between the loader's corners and the verifier's outline:
two routes of one projection, measured to agree to 5e-9 m; the rest is for the PROJ
version and rounding of a ``crs`` import's datum shift."""
PLACEMENT_RTOL = 1e-7
"""Further disagreement allowed per metre from the origin (m/m): 1 cm at 100 km."""
COVER_RTOL = 1e-6
"""Share of a feature's area its prisms may leave uncovered (after shrinking the uncovered
part by :func:`tolerance_m`, which takes the slivers two routes leave along an edge)."""
HEIGHT_TOL_M = 1e-6
"""Disagreement (m) allowed between a prism's base or roof and the feature's tags."""
FOOT_M = 0.3048
"""One international foot (m)."""
_UNITS = {"": 1.0, "m": 1.0, "metre": 1.0, "metres": 1.0, "meter": 1.0, "meters": 1.0,
          "ft": FOOT_M, "foot": FOOT_M, "feet": FOOT_M, "'": FOOT_M}
"""Units of a length tag the verifier reads, in metres."""


class UnreadableError(ValueError):
    """A feature's tag the verifier cannot read."""


def tolerance_m(d_m: np.ndarray | float) -> np.ndarray:
    """Disagreement (m) allowed at ``d_m`` metres from the origin: ``0.01 m + 1e-7 d``."""
    return PLACEMENT_TOL_M + PLACEMENT_RTOL * np.asarray(d_m, float)


def _number(text: str, what: str) -> float:
    """A decimal number as OSM writes it (``12``, ``12.5``, ``12,5``), finite."""
    text = text.strip().replace(",", ".")
    if not text or any(c not in "+-.0123456789" for c in text):
        raise UnreadableError(f"{what} is no number")
    try:
        value = float(text)
    except ValueError:
        raise UnreadableError(f"{what} is no number") from None
    if not math.isfinite(value):
        raise UnreadableError(f"{what} is not finite")
    return value


def metres(value: Any) -> float | None:
    r"""A length tag in metres, by the verifier's own reading; None when missing or blank.

    A number; or a string: a number and an optional unit (``"12"``, ``"12 m"``, ``"12.5"``,
    ``"12,5"``, ``"40 ft"``, ``"40'"``), or feet and inches (``"12'6\""``,
    ``"12 ft 6 in"``).

    Raises:
        UnreadableError: Anything else.
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise UnreadableError(f"{value!r} is no length")
    if not isinstance(value, str):
        if not math.isfinite(value):
            raise UnreadableError(f"{value!r} is not finite")
        return float(value)
    text = value.strip().lower()
    if not text:
        return None
    for feet_mark in ("'", "feet", "foot", "ft"):
        head, sep, tail = text.partition(feet_mark)
        inches = tail.strip()
        if sep and inches and (inches.endswith('"') or inches.endswith("in")):
            inches = inches[:-1] if inches.endswith('"') else inches[:-2]
            return (_number(head, repr(value)) + _number(inches, repr(value)) / 12.0) * FOOT_M
    digits = len(text) - len(text.lstrip("+-.,0123456789"))
    unit = text[digits:].strip()
    if unit not in _UNITS:
        raise UnreadableError(f"{value!r}: unit {unit!r} is none of m, ft")
    return _number(text[:digits], repr(value)) * _UNITS[unit]


def storeys(value: Any) -> float | None:
    """A storey count tag (``2``, ``"2"``, ``"2.5"``); None when missing or blank.

    Raises:
        UnreadableError: Anything else, or a negative count.
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise UnreadableError(f"{value!r} is no number of storeys")
    n = _number(value, repr(value)) if isinstance(value, str) else float(value)
    if not math.isfinite(n) or n < 0.0:
        raise UnreadableError(f"{value!r} is no number of storeys")
    return n


def tagged_heights(props: Any, imp: Any) -> tuple[float, float]:
    """``(base, roof)`` (m above ground) a feature's tags give, by the import's settings.

    The roof: the ``height_property`` tag; else ``levels_property`` storeys (more than
    none) times ``level_height_m``; else ``default_height_m``. The base: the
    ``min_height_property`` tag; else ``min_level_property`` storeys times
    ``level_height_m``; else the ground.

    Raises:
        UnreadableError: For a tag :func:`metres` or :func:`storeys` cannot read, or no roof.
    """
    props = props if isinstance(props, dict) else {}

    def tag(key: str | None, read: Any) -> float | None:
        if not key:
            return None
        try:
            return read(props.get(key))
        except UnreadableError as exc:
            raise UnreadableError(f"tag {key!r}: {exc}") from None

    roof = tag(imp.height_property, metres)
    if roof is None:
        levels = tag(imp.levels_property, storeys)
        roof = levels * imp.level_height_m if levels else imp.default_height_m
    if roof is None:
        raise UnreadableError("no height tag and no default_height_m")
    base = tag(imp.min_height_property, metres)
    if base is None:
        levels = tag(imp.min_level_property, storeys)
        base = levels * imp.level_height_m if levels is not None else 0.0
    return float(base), float(roof)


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


def _projection(imp: Any) -> Any:
    """Raw coordinates (n x 2) to local metres, by the verifier's route (see the module)."""
    if imp.coordinates == "local":
        return lambda xy: xy
    from pyproj import Geod, Transformer

    lon0, lat0 = (float(v) for v in imp.origin_lonlat)
    geod = Geod(ellps="WGS84")
    to_lonlat = (None if imp.coordinates == "lonlat" else
                 Transformer.from_crs(imp.crs, "EPSG:4326", always_xy=True))

    def project(xy: np.ndarray) -> np.ndarray:
        lon, lat = (xy[:, 0], xy[:, 1]) if to_lonlat is None else (
            np.asarray(v, float) for v in to_lonlat.transform(xy[:, 0], xy[:, 1]))
        az, _, s = geod.inv(np.full(len(xy), lon0), np.full(len(xy), lat0), lon, lat)
        az = np.radians(np.asarray(az, float))
        return np.column_stack([s * np.sin(az), s * np.cos(az)])

    return project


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


def _crossings(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """How many edges of ``ring`` a ray from each point (n x 2) due east crosses."""
    a, b = ring, np.roll(ring, -1, axis=0)  # a closed ring's last edge is of zero length
    px, py = points[:, :1], points[:, 1:]
    straddles = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return np.sum(straddles & (x > px), axis=1)


def _even_odd(polygons: list[list[np.ndarray]]) -> Any:
    """The area of raw polygons (rings n x 2, maybe self-crossing) by the even-odd rule.

    Per polygon, its rings are noded into faces, and a face is inside when a ray from a
    point of it crosses the rings an odd number of times (a self-crossing ring is its
    lobes, a hole is open); the polygons are then joined. The verifier's own repair of an
    invalid footprint, by no ``make_valid``.
    """
    import shapely

    areas = []
    for rings in polygons:
        lines = shapely.node(shapely.multilinestrings([shapely.linestrings(r) for r in rings]))
        faces = shapely.get_parts(shapely.polygonize(shapely.get_parts(lines)))
        if not len(faces):
            continue
        points = shapely.get_coordinates(shapely.point_on_surface(faces))
        odd = sum(_crossings(points, r) for r in rings) % 2 == 1
        areas.extend(faces[odd])
    return shapely.union_all(areas)


def _disagreement(outline: list[list[np.ndarray]], prisms: list[np.ndarray], tol: float
                  ) -> tuple[float, float, float]:
    """``(off_m, uncovered_m2, area_m2)`` of a feature's prisms against its outline.

    ``off_m``: the largest distance of a prism corner from the outline, or (valid outline)
    of an outline vertex from the prisms. ``uncovered_m2``: the area of the outline (an
    invalid one's by :func:`_even_odd`) the prisms leave uncovered, shrunk by ``tol`` when
    more than :data:`COVER_RTOL` of it; ``area_m2`` the outline's. Inf for an outline
    without a ring, with a vertex pyproj could not project, or that shapely cannot make a
    polygon of.
    """
    import shapely

    rings = [r for poly in outline for r in poly if len(r) >= 2]
    if not rings or not all(np.all(np.isfinite(r)) for r in rings):
        return float("inf"), float("inf"), 0.0
    edges = shapely.multilinestrings([shapely.linestrings(r) for r in rings])
    corners = shapely.points(np.concatenate(prisms))
    worst = float(shapely.distance(edges, corners).max())
    pieces = shapely.union_all(shapely.convex_hull([shapely.multipoints(xy) for xy in prisms]))
    try:
        polys = shapely.MultiPolygon([shapely.Polygon(p[0], p[1:]) for p in outline])
        whole = polys if polys.is_valid else _even_odd(outline)
    except (ValueError, shapely.errors.GEOSException):
        return worst, float("inf"), 0.0
    if polys.is_valid:
        vertices = shapely.points(np.concatenate(rings))
        worst = max(worst, float(shapely.distance(pieces, vertices).max()))
    gap = shapely.difference(whole, pieces)
    if gap.area > COVER_RTOL * whole.area:  # slivers along the edges: shrunk away
        gap = shapely.buffer(gap, -tol)
    return worst, float(gap.area), float(whole.area)


def _height_faults(feature: Any, imp: Any, placed: list[Region]) -> dict[str, dict[str, Any]]:
    """The prisms of a feature whose base or roof is not what its tags give, by name."""
    f = placed[0].placed.feature
    try:
        base, roof = tagged_heights(feature.get("properties") if isinstance(
            feature, dict) else None, imp)
    except UnreadableError as exc:
        return {r.name: {"feature": f, "reason": f"the verifier cannot read the heights: "
                         f"{exc}"} for r in placed}
    out = {}
    for r in placed:
        got = (r.placed.base_m, r.placed.top_m)
        if not (abs(got[0] - base) <= HEIGHT_TOL_M and abs(got[1] - roof) <= HEIGHT_TOL_M):
            out[r.name] = {"feature": f, "base_m": got[0], "top_m": got[1],
                           "tagged_base_m": base, "tagged_roof_m": roof}
    return out


def _skipped(feature: Any, imp: Any) -> bool:
    """Whether the import's ``skip`` leaves this feature out: a point or line, never an area."""
    geom = feature.get("geometry") if isinstance(feature, dict) else None
    kind = geom.get("type") if isinstance(geom, dict) else None
    return kind in (getattr(imp, "skip", None) or []) and kind in ("Point", "MultiPoint",
                                                                   "LineString",
                                                                   "MultiLineString")


def _check_import(k: int, imp: Any, base_dir: Path, regions: list[Region]) -> dict[str, Any]:
    """The placement of one import's prisms (``regions``: those of import ``k``)."""
    by_feature: dict[int, list[Region]] = {}
    for r in regions:
        by_feature.setdefault(r.placed.feature, []).append(r)
    out: dict[str, Any] = {"import": k, "file": imp.file, "coordinates": imp.coordinates,
                           "prisms": len(regions)}
    try:
        features = _features(imp, base_dir)
        project = _projection(imp)
    except Exception as exc:  # noqa: BLE001 -- any failure to read or project is a verdict
        return {**out, "reason": f"{type(exc).__name__}: {exc}", "misplaced": {},
                "uncovered": {}, "heights": {}, "passed": False}
    wanted = sorted(f for f in by_feature if 0 <= f < len(features))
    outlines, unreadable = _outlines(features, wanted, project)
    misplaced: dict[str, dict[str, float]] = {}
    uncovered: dict[str, dict[str, float]] = {}
    heights: dict[str, dict[str, Any]] = {}
    worst = 0.0
    for f, outline in zip(wanted, outlines, strict=True):
        heights.update(_height_faults(features[f], imp, by_feature[f]))
        if f in unreadable:
            continue
        reach = max((float(np.hypot(*r.T).max()) for p in outline for r in p), default=0.0)
        tol = float(tolerance_m(reach))
        off, gap, area = _disagreement(outline, [r.placed.footprint_xy for r in by_feature[f]],
                                       tol)
        worst = max(worst, off)
        for r in by_feature[f]:
            if not off <= tol:
                misplaced[r.name] = {"feature": f, "off_m": off, "tolerance_m": tol}
            if not gap <= COVER_RTOL * area:
                uncovered[r.name] = {"feature": f, "uncovered_m2": gap, "area_m2": area}
    skipped = sorted(f for f in set(range(len(features))) - set(by_feature)
                     if _skipped(features[f], imp))
    unplaced = sorted(set(range(len(features))) - set(by_feature) - set(skipped))
    stray = sorted(f for f in by_feature if not 0 <= f < len(features))
    return {**out, "features": len(features), "worst_m": worst, "misplaced": misplaced,
            "uncovered": uncovered, "heights": heights, "unplaced_features": unplaced,
            "skipped_features": skipped,
            "unreadable_features": unreadable + stray,
            "passed": not (misplaced or uncovered or heights or unplaced or unreadable
                           or stray)}


def check_placement(sc: Any, regions: list[Region]) -> dict[str, Any]:
    """Every footprint prism among ``regions`` held to its raw feature (see the module).

    Returns:
        ``{"imports": [...], "misplaced": [names], "passed": bool}``: per import the
        worst disagreement (m) and the prisms off their outline (``misplaced``), not
        covering it (``uncovered``) or at other heights than its tags (``heights``);
        ``misplaced`` at the top names the prisms of all three.
    """
    base_dir = Path(sc.source).parent
    imports = []
    for k, imp in enumerate(sc.footprints):
        own = [r for r in regions if r.placed is not None and r.placed.imp == k]
        imports.append(_check_import(k, imp, base_dir, own))
    names = list(dict.fromkeys(n for i in imports for key in ("misplaced", "uncovered",
                                                              "heights") for n in i[key]))
    return {"projection": "geodesic distance and azimuth from origin_lonlat (pyproj Geod, "
                          "WGS84): the azimuthal equidistant plane",
            "tolerance": "0.01 m + 1e-7 d, d from the origin; cover to 1e-6 of the area; "
                         "heights to 1e-6 m",
            "imports": imports, "misplaced": names,
            "passed": all(i["passed"] for i in imports)}
