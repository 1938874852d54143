"""Building footprints from GeoJSON, as OpenStreetMap gives them: one prism per convex piece.

* **Coordinates**: local metres; WGS84 longitude/latitude, or any CRS pyproj knows,
  projected by pyproj onto the azimuthal equidistant plane at a stated origin (east, north;
  distances and bearings from the origin exact, the antimeridian crossed). Checked at the
  boundary (:mod:`~avoidopt.scenario.coordinates`): projected metres declared as degrees,
  degrees declared as metres, buildings far from the origin or beyond
  :data:`~avoidopt.scenario.fields.MAX_LENGTH_M` are refused, one line per import.
* **Shape**: a footprint is a shapely polygon, inner rings (courtyards) honoured. An
  invalid one (self-intersecting) is repaired with ``make_valid`` (a MultiPolygon part by
  part, then joined: :func:`_repaired`) or refused; one of zero
  area is refused. A non-convex or holed footprint is split into convex pieces that
  cover it exactly (:func:`convex_pieces`), or replaced by its convex hull, or refused.
* **Heights** as OSM tags them: ``height`` is the roof above ground, ``min_height`` the
  base; else ``building:levels`` / ``building:min_level`` times a storey height; else a
  default. Strings with units (``"12 m"``, ``"40 ft"``) are read.
* **Names**: the feature's name; a blank or repeated one becomes unique with the feature's
  id (OSM ``osm_id``, ``@id`` or the feature's ``id``) or its index. Pieces are
  ``<name>/1``, ``<name>/2``, ...
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.errors import Problem, ShapeError
from avoidopt.scenario.coordinates import (
    CoordinateError,
    check_local,
    check_local_import,
    check_lonlat,
    lonlat_to_local,
    to_local,
)
from avoidopt.scenario.volumes import FootprintImport
from avoidopt.shapes import CanonicalPV, Polytope

FOOT_M = 0.3048
"""One international foot (m)."""
CONVEX_RTOL = 1e-9
"""A polygon is convex when its area is its hull's to this relative tolerance."""
MIN_PIECE_AREA_RTOL = 1e-9
"""Triangles of a split below this share of the footprint's area are slivers of
collinear vertices (zero area up to rounding): merged, never a prism of their own."""


_LENGTH = re.compile(r"^\s*([+-]?\d+(?:[.,]\d+)?)\s*(m|metres?|meters?|ft|feet|')?\s*"
                     r"(?:(\d+(?:\.\d+)?)\s*(?:\"|in))?\s*$", re.IGNORECASE)


def length_m(value: Any) -> float | None:
    r"""A length tag in metres: a number, or a string with an optional unit; None if blank.

    ``12``, ``"12"``, ``"12.5 m"``, ``"12,5"``, ``"40 ft"``, ``"12'6\""`` (feet and inches).

    Raises:
        ValueError: For a value that is not a length.
    """
    if value is None or isinstance(value, bool):
        if isinstance(value, bool):
            raise ValueError(f"{value!r} is not a length")
        return None
    if isinstance(value, int | float):
        return float(value)
    text = str(value).strip()
    if not text:
        return None
    match = _LENGTH.match(text)
    if not match:
        raise ValueError(f"{value!r} is not a length (a number of metres, or '12 m', '40 ft')")
    number = float(match.group(1).replace(",", "."))
    unit = (match.group(2) or "m").lower()
    if unit in ("ft", "feet", "'"):
        return number * FOOT_M + float(match.group(3) or 0.0) * FOOT_M / 12.0
    if match.group(3):
        raise ValueError(f"{value!r} is not a length: inches after metres")
    return number


def _levels(value: Any) -> float | None:
    """A storey count tag (``"2"``, ``3``, ``"2.5"``); None if blank."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        n = float(str(value).strip().replace(",", "."))
    except ValueError:
        raise ValueError(f"{value!r} is not a number of storeys") from None
    if not np.isfinite(n) or n < 0:
        raise ValueError(f"{value!r} is not a number of storeys")
    return n


def heights_m(props: dict[str, Any], spec: FootprintImport) -> tuple[float, float]:
    """``(base, roof)`` above ground (m) of a feature, from its tags as OSM sets them.

    Raises:
        ValueError: For a tag that cannot be read, no height and no default, or a roof
            not above the base.
    """
    def tag(key: str | None) -> Any:
        return props.get(key) if key else None

    roof = length_m(tag(spec.height_property))
    if roof is None:
        levels = _levels(tag(spec.levels_property))
        roof = levels * spec.level_height_m if levels else None
    if roof is None:
        roof = spec.default_height_m
    if roof is None:
        keys = " or ".join(repr(k) for k in (spec.height_property, spec.levels_property) if k)
        raise ValueError(f"no height ({keys}) and no default_height_m")
    base = length_m(tag(spec.min_height_property))
    if base is None:
        levels = _levels(tag(spec.min_level_property))
        base = levels * spec.level_height_m if levels is not None else 0.0
    if not (np.isfinite(roof) and np.isfinite(base)):
        raise ValueError(f"heights must be finite, got base {base}, roof {roof}")
    if roof <= base:
        raise ValueError(f"roof ({roof:g} m) must be above the base ({base:g} m); "
                         f"{spec.height_property!r} is the roof's height above ground")
    return float(base), float(roof)


def _is_convex(poly: Any) -> bool:
    return not poly.interiors and poly.convex_hull.area - poly.area <= CONVEX_RTOL * poly.area


def convex_pieces(poly: Any) -> list[Any]:
    """Convex polygons whose union is ``poly`` (holes honoured) and that overlap nowhere.

    Shapely's constrained Delaunay triangulation of the polygon, then adjacent pieces
    merged while their union stays convex (Hertel and Mehlhorn's greedy bound: at most
    four times the fewest pieces), largest first.
    """
    import shapely

    if _is_convex(poly):
        return [poly]
    tris = list(shapely.constrained_delaunay_triangles(poly).geoms)
    pieces = sorted((t for t in tris if t.area > 0.0), key=lambda t: -t.area)
    merged = True
    while merged:
        merged = False
        for a in range(len(pieces)):
            for b in range(a + 1, len(pieces)):
                shared = pieces[a].intersection(pieces[b])
                if shared.length <= 0.0 or shared.geom_type not in ("LineString",
                                                                    "MultiLineString"):
                    continue
                union = shapely.union(pieces[a], pieces[b])
                if union.geom_type == "Polygon" and _is_convex(union):
                    pieces[a] = union
                    del pieces[b]
                    merged = True
                    break
            if merged:
                break
    return pieces


def _vertices(piece: Any) -> np.ndarray:
    """A convex piece's corners (n x 2, m) in order, collinear points dropped."""
    ring = np.asarray(piece.convex_hull.exterior.coords, float)
    return ring[:-1]


SKIPPABLE = ("Point", "MultiPoint", "LineString", "MultiLineString")
"""Geometry types a footprint import may ``skip``: they hold no area (a GeometryCollection
may hold a building, and is never skipped)."""


def _geometry(geometry: Any, spec: FootprintImport) -> Any:
    """The feature's footprint as a shapely (Multi)Polygon in local metres."""
    import shapely
    from shapely.geometry import shape

    if not isinstance(geometry, dict):
        raise ValueError("feature has no geometry")
    kind = geometry.get("type")
    if kind not in ("Polygon", "MultiPolygon"):
        raise ValueError(f"geometry type {kind!r} is not a Polygon or MultiPolygon")
    try:
        geom = shape(geometry)
    except (ValueError, TypeError, IndexError, AttributeError, shapely.errors.GEOSException):
        raise ValueError(f"{kind} coordinates cannot be read") from None
    xy = shapely.get_coordinates(geom)
    if not len(xy) or not np.all(np.isfinite(xy)):
        raise ValueError("coordinates must be finite")
    if spec.coordinates == "lonlat":
        check_lonlat(xy)
        origin = spec.origin_lonlat
        geom = shapely.transform(geom, lambda c: lonlat_to_local(c, origin))
    elif spec.coordinates == "crs":
        crs, origin = str(spec.crs), spec.origin_lonlat
        geom = shapely.transform(geom, lambda c: to_local(c, crs, origin))
        if not np.all(np.isfinite(shapely.get_coordinates(geom))):
            raise ValueError(f"coordinates outside {spec.crs}'s area cannot be projected")
    return geom


def _repaired(geom: Any) -> Any:
    """An invalid (Multi)Polygon made valid: ``make_valid`` of each polygon, then joined.

    A self-crossing ring becomes its lobes. The parts of a MultiPolygon are repaired one by
    one and joined: ``make_valid`` of the whole reads where two parts overlap as a hole
    (two overlapping 10 m squares, 5 m apart each way, lose their 25 m^2 overlap), and
    the overlap of two parts of a building is building.
    """
    import shapely

    if geom.geom_type != "MultiPolygon":
        return shapely.make_valid(geom)
    parts = [shapely.make_valid(p) for p in geom.geoms]
    return shapely.union_all([q for g in parts for q in shapely.get_parts(g)
                              if q.geom_type in ("Polygon", "MultiPolygon")])


def _polygons(geom: Any, spec: FootprintImport, warn: list[str]) -> list[Any]:
    """The valid polygons of a footprint (repaired, or refused, when invalid)."""
    import shapely

    if not geom.is_valid:
        why = shapely.is_valid_reason(geom)
        if spec.invalid == "error":
            raise ValueError(f"footprint is invalid ({why})")
        geom = _repaired(geom)
        warn.append(f"invalid footprint ({why}) repaired")
    parts = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type in ("Polygon",
                                                                          "MultiPolygon")]
    polys = [p for g in parts for p in getattr(g, "geoms", [g])]
    if not polys or sum(p.area for p in polys) <= 0.0:
        raise ValueError("footprint has zero area")
    return [p for p in polys if p.area > 0.0]


@dataclass(frozen=True)
class Building:
    """One feature of a footprint import.

    Attributes:
        name: Its unique name (pieces are ``<name>/k``).
        pieces: Convex pieces covering it (n x 2 corners each, m).
        base_m: Base above ground (m).
        roof_m: Roof above ground (m).
        where: Key path of the feature, for problems.
        feature: Index of the feature in the FeatureCollection.
    """

    name: str
    pieces: tuple[np.ndarray, ...]
    base_m: float
    roof_m: float
    where: str
    feature: int = -1

    def piece_names(self) -> list[str]:
        """``name`` for a single piece, else ``name/1``, ``name/2``, ..."""
        if len(self.pieces) == 1:
            return [self.name]
        return [f"{self.name}/{k}" for k in range(1, len(self.pieces) + 1)]


def _feature_id(feat: dict, props: dict, spec: FootprintImport) -> str | None:
    for v in (props.get(spec.id_property) if spec.id_property else None, props.get("@id"),
              feat.get("id")):
        if v is not None and str(v).strip():
            return str(v).strip().replace("/", "-")
    return None


def buildings(spec: FootprintImport, where: str, file: str, base_dir: Path | None,
              taken: set[str]) -> tuple[list[Building], list[Problem], list[Problem]]:
    """The buildings of one import: ``(buildings, problems, warnings)``.

    ``taken`` holds the PV names already used; it is extended with the new ones.
    """
    import shapely

    path = geojson_path(spec.file, base_dir)
    try:
        data = spec.geojson if spec.geojson is not None else json.loads(
            path.read_text(encoding="utf-8"))
    except OSError as exc:
        return [], [Problem(file, f"{where}.file", f"cannot read {path}: {exc.strerror}")], []
    except ValueError as exc:
        return [], [Problem(file, f"{where}.file", f"{path} is not JSON: {exc}")], []
    features = data.get("features") if isinstance(data, dict) else None
    if not isinstance(features, list):
        return [], [Problem(file, f"{where}.file", f"{path} is not a GeoJSON "
                                                    "FeatureCollection")], []
    out: list[Building] = []
    problems: list[Problem] = []
    repaired: list[Problem] = []
    if not features:  # a warning, not silence: an export that came out empty
        repaired.append(Problem(file, f"{where}.file", f"{path.name} has no features: "
                                "no buildings imported from it"))
    hulls: list[str] = []
    misplaced: dict[str, tuple[str, list[int]]] = {}  # remedy -> (first message, features)
    extent: list[tuple[np.ndarray, np.ndarray, float]] = []  # (lo, hi, area) of each read
    skipped: dict[str, int] = {}
    for i, feat in enumerate(features):
        at = f"{where}: {path.name} feature {i}"
        feat = feat if isinstance(feat, dict) else {}
        kind = (feat.get("geometry") or {}).get("type") \
            if isinstance(feat.get("geometry"), dict) else None
        if kind in spec.skip:
            skipped[kind] = skipped.get(kind, 0) + 1
            continue
        if kind in SKIPPABLE:  # no building at all: said before any missing height
            problems.append(Problem(file, at, f"geometry type {kind!r} is not a Polygon or "
                                    f"MultiPolygon (skip: [{kind}] leaves such features out)"))
            continue
        props = feat.get("properties") or {}
        props = props if isinstance(props, dict) else {}
        warn: list[str] = []
        try:
            base, roof = heights_m(props, spec)
            geom = _geometry(feat.get("geometry"), spec)
            polys = _polygons(geom, spec, warn)
            corners, area = shapely.get_coordinates(geom), sum(p.area for p in polys)
            check_local(corners, area, spec)
            extent.append((corners.min(axis=0), corners.max(axis=0), area))
            pieces = []
            for poly in polys:
                if _is_convex(poly):
                    pieces.append(poly)
                elif spec.nonconvex == "error":
                    raise ValueError("footprint is not convex" if not poly.interiors
                                     else "footprint has an inner ring (courtyard)")
                elif spec.nonconvex == "hull":
                    pieces.append(poly.convex_hull)
                    hulls.append(at)
                else:
                    pieces.extend(convex_pieces(poly))
        except CoordinateError as exc:
            misplaced.setdefault(exc.remedy, (str(exc), []))[1].append(i)
            continue
        except (ValueError, ShapeError, IndexError, TypeError) as exc:
            problems.append(Problem(file, at, str(exc) or type(exc).__name__))
            continue
        name = _unique_name(props, feat, spec, path, i, taken, len(pieces))
        b = Building(name, tuple(_vertices(p) for p in pieces), base, roof, at, i)
        taken.update(b.piece_names())
        taken.add(name)
        out.append(b)
        repaired.extend(Problem(file, at, f"{name!r}: {w}") for w in warn)
    if skipped:
        repaired.append(Problem(file, f"{where}.skip", f"skipped {sum(skipped.values())} "
                                "features of " + path.name + ": " + ", ".join(
                                    f"{n} {k}" for k, n in sorted(skipped.items()))))
    if spec.coordinates == "local" and out:
        try:
            check_local_import(np.min([e[0] for e in extent], axis=0),
                               np.max([e[1] for e in extent], axis=0), max(e[2] for e in extent))
        except CoordinateError as exc:
            misplaced.setdefault(exc.remedy, (str(exc), []))[1].extend(b.feature for b in out)
            out, repaired, hulls = [], [], []
    for msg, idx in misplaced.values():  # one line for an import's every feature
        plural = "s" if len(idx) > 1 else ""
        problems.append(Problem(file, f"{where}: {path.name} feature{plural} "
                                f"{_list([str(k) for k in sorted(idx)])}", msg))
    if hulls:  # one line for them all
        plural = "s" if len(hulls) > 1 else ""
        repaired.append(Problem(file, f"{where}: {path.name}", f"{len(hulls)} non-convex "
                                f"footprint{plural} replaced by their convex hull{plural} "
                                f"(features {_list([h.rsplit(' ', 1)[-1] for h in hulls])})"))
    return out, problems, repaired


def _list(items: list[str], most: int = 8) -> str:
    return ", ".join(items[:most]) + (f" and {len(items) - most} more" if len(items) > most
                                      else "")


def _unique_name(props: dict, feat: dict, spec: FootprintImport, path: Path, index: int,
                 taken: set[str], pieces: int = 1) -> str:
    """The feature's name, made unique (blank or repeated: with its id or index).

    A name is free when it and every one of its ``pieces`` names (``<name>/k``) are: a PV
    called ``blk/1`` keeps a split ``blk`` from naming its first piece the same.
    """
    def free(name: str) -> bool:
        own = [name] if pieces == 1 else [name] + [f"{name}/{k}" for k in range(1, pieces + 1)]
        return not any(n in taken for n in own)

    label = props.get(spec.name_property) if spec.name_property else None
    label = str(label).strip().replace("/", "-") if label is not None else ""
    ident = _feature_id(feat, props, spec) or str(index)
    candidates = [label] if label else []
    candidates += [f"{label or path.stem}-{ident}", f"{label or path.stem}-{index}"]
    for name in candidates:
        if free(name):
            return name
    k = 2
    while not free(f"{candidates[-1]}-{k}"):
        k += 1
    return f"{candidates[-1]}-{k}"


def import_footprints(spec: FootprintImport, where: str, file: str, base_dir: Path | None,
                      taken: set[str]) -> tuple[list[CanonicalPV], list[Problem], list[Problem]]:
    """PVs from one footprint import: one prism per convex piece.

    Args:
        spec: The import settings.
        where: Key path of the import in the scenario (``footprints[0]``).
        file: Scenario file, for problems.
        base_dir: Folder relative file names are resolved from.
        taken: PV names already used (extended with the new ones).

    Returns:
        ``(pvs, problems, warnings)``.
    """
    found, problems, warnings = buildings(spec, where, file, base_dir, taken)
    pvs = []
    for b in found:
        for name, xy in zip(b.piece_names(), b.pieces, strict=True):
            try:
                pvs.append(Polytope.extruded(xy, b.base_m, b.roof_m - b.base_m).canonical(name))
            except (ValueError, ShapeError, IndexError) as exc:
                problems.append(Problem(file, b.where, f"{name!r}: {exc}"))
    return pvs, problems, warnings


def footprint_prisms(spec: FootprintImport, base_dir: Path | None, taken: set[str]
                     ) -> list[tuple[str, np.ndarray, float, float, int]]:
    """The prisms of a (valid) footprint import, as plain numbers.

    Each is ``(name, footprint_xy_m, base_z_m, height_m, feature)``: a convex piece's
    corners (n x 2, m, local coordinates: a projected import's aeqd plane), its base and
    its height above the base, and the index of the feature it is a piece of.
    ``taken`` holds the names already used (the scenario's PVs and earlier imports, as the
    loader carries them) and is extended with the new ones: the names are the loader's.
    """
    found, _, _ = buildings(spec, "footprints", "<scenario>", base_dir, taken)
    return [(name, xy, b.base_m, b.roof_m - b.base_m, b.feature) for b in found
            for name, xy in zip(b.piece_names(), b.pieces, strict=True)]


def geojson_path(file: str, base_dir: Path | None) -> Path:
    """Where a footprint import's ``file`` is: relative paths are from ``base_dir``."""
    path = Path(file)
    return base_dir / path if not path.is_absolute() and base_dir is not None else path
