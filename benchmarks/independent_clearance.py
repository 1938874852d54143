r"""An independent check of how close a flown path came to a scenario's buildings.

This script shares **no code** with the ``avoidopt`` package (it imports nothing from it):
it reads the episode record that ``avoidopt simulate`` wrote (``episode.json``: the flown
path ``flown.t/xc/yc/zc`` and the clearance asked, ``safety.margin_m``) and the scenario
YAML, reads the raw GeoJSON of each ``footprints`` import itself, and measures the least
distance from the path to the buildings with shapely and pyproj alone.

* **Projection**: longitude/latitude go onto a plane centred on the import's
  ``origin_lonlat`` with pyproj: azimuthal equidistant (``aeqd``, the default) or
  transverse Mercator (``tmerc``); ``--projection both`` runs both and compares them. The
  product's own tangent-plane projection may differ from either by centimetres to metres
  at 1 km from the origin, so the projection used is always reported.
* **Buildings**: every Polygon / MultiPolygon feature (outer rings minus holes, repaired
  with ``make_valid`` if invalid) is the solid {(x, y, z): (x, y) in the footprint,
  base <= z <= roof}. Heights as OSM tags them: ``height`` is the roof above ground,
  ``min_height`` the base (``"12"``, ``"12 m"``, ``"40 ft"``, ``"12'6\""``); without
  ``height``, ``building:levels`` x 3 m (and ``building:min_level`` x 3 m for the base);
  else the import's ``default_height_m``. The import's ``*_property`` and
  ``level_height_m`` keys are honoured when given.
* **Distance** from a point to a solid: ``hypot(d_xy, d_z)``, with ``d_xy`` shapely's
  distance to the footprint (0 inside) and ``d_z = max(base - z, z - roof, 0)``; exact for
  a vertical extrusion. Inside the solid it is minus the depth (the smaller of the
  distance to the footprint's boundary and to the nearer of base and roof).
* **Chords**: the path is checked along the straight chords between samples, cut into
  pieces of at most 0.25 m. The distance is 1-Lipschitz, so the least value at the piece
  ends minus half the piece length is a sound lower bound over the whole polyline (the
  real, curved path between samples sags from its chord by millimetres at most).
* **Prohibited volumes**: only static vertical extrusions are handled (``prism``,
  ``cylinder``, ``box`` with yaw only); any other kind or a moving one is refused.

Usage: ``python benchmarks/independent_clearance.py EPISODE.json SCENARIO.yaml [--json]
[--projection aeqd|tmerc|both]``. Exit code 0: pass, 1: fail, 2: bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml
from pyproj import Transformer
from shapely.geometry import MultiPolygon, Polygon

PIECE_M = 0.25
"""Longest piece (m) of a chord between two evaluated points."""
SEARCH_EXTRA_M = 50.0
"""Buildings farther than margin + this (m) from the path are not measured."""
FOOT_M = 0.3048
"""One international foot (m)."""
NEAREST_SHOWN = 10
"""How many of the nearest buildings are listed."""


class InputError(Exception):
    """An input that cannot be read or checked (exit code 2)."""


@dataclass
class Solid:
    """A vertical extrusion: footprint (local metres) from base to roof (m)."""

    label: str
    geom: Any
    base: float
    roof: float


@dataclass
class Path3:
    """The flown path: samples and the chord points evaluated along it."""

    t: np.ndarray
    xyz: np.ndarray
    pts_t: np.ndarray
    pts: np.ndarray
    half_piece: np.ndarray


# --- reading -------------------------------------------------------------------------------

_LENGTH = re.compile(
    r"^\s*([+-]?\d+(?:[.,]\d+)?|[+-]?[.,]\d+)\s*"
    r"(m|metres?|meters?|ft|feet|foot|'|)\s*(?:(\d+(?:\.\d+)?)\s*(?:\"|in|inch|inches))?\s*$",
    re.IGNORECASE)


def parse_length(value: Any, what: str) -> float | None:
    r"""A length tag in metres (number, ``"12 m"``, ``"40 ft"``, ``"12'6\""``); None if blank."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise InputError(f"{what}: {value!r} is not a length")
    if isinstance(value, int | float):
        return float(value)
    text = str(value).strip()
    if not text:
        return None
    m = _LENGTH.match(text)
    if not m:
        raise InputError(f"{what}: {value!r} is not a length")
    number = float(m.group(1).replace(",", "."))
    unit = m.group(2).lower()
    inches = float(m.group(3)) if m.group(3) else 0.0
    if unit in ("ft", "feet", "foot", "'"):
        return (number + inches / 12.0) * FOOT_M
    if m.group(3):
        raise InputError(f"{what}: {value!r} has inches without feet")
    return number


def parse_levels(value: Any, what: str) -> float | None:
    """A storey count tag; None if blank."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        n = float(str(value).strip().replace(",", "."))
    except ValueError:
        raise InputError(f"{what}: {value!r} is not a number of storeys") from None
    if not math.isfinite(n) or n < 0:
        raise InputError(f"{what}: {value!r} is not a number of storeys")
    return n


def heights(props: dict[str, Any], imp: dict[str, Any], what: str) -> tuple[float, float]:
    """``(base, roof)`` (m above ground) of a feature from its OSM tags."""
    def key(name: str, default: str) -> str | None:
        return imp.get(name, default)

    level_m = float(imp.get("level_height_m", 3.0))
    hk, mhk = key("height_property", "height"), key("min_height_property", "min_height")
    lk, mlk = key("levels_property", "building:levels"), key("min_level_property",
                                                             "building:min_level")
    roof = parse_length(props.get(hk) if hk else None, f"{what} {hk}")
    if roof is None and lk:
        levels = parse_levels(props.get(lk), f"{what} {lk}")
        roof = levels * level_m if levels else None
    if roof is None:
        roof = imp.get("default_height_m")
        if roof is None:
            raise InputError(f"{what}: no height, no levels and no default_height_m")
        roof = float(roof)
    base = parse_length(props.get(mhk) if mhk else None, f"{what} {mhk}")
    if base is None and mlk:
        levels = parse_levels(props.get(mlk), f"{what} {mlk}")
        base = levels * level_m if levels is not None else None
    base = 0.0 if base is None else base
    if not (math.isfinite(roof) and math.isfinite(base)) or roof <= base:
        raise InputError(f"{what}: roof {roof:g} m is not above base {base:g} m")
    return base, roof


def proj_string(kind: str, lon0: float, lat0: float) -> str:
    """PROJ string of the local plane centred on (lon0, lat0)."""
    if kind == "aeqd":
        return f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +datum=WGS84 +units=m +no_defs"
    return (f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 "
            "+datum=WGS84 +units=m +no_defs")


def polygons_of(geometry: dict[str, Any] | None) -> list[list[list[list[float]]]]:
    """The polygons (lists of rings) of a GeoJSON geometry; [] for any other type."""
    if not geometry:
        return []
    if geometry.get("type") == "Polygon":
        return [geometry["coordinates"]]
    if geometry.get("type") == "MultiPolygon":
        return list(geometry["coordinates"])
    if geometry.get("type") == "GeometryCollection":
        return [p for g in geometry.get("geometries", []) for p in polygons_of(g)]
    return []


def read_footprints(imp: dict[str, Any], where: str, base_dir: Path, projection: str,
                    notes: list[str]) -> list[Solid]:
    """The solids of one ``footprints`` import."""
    if not isinstance(imp, dict) or ("file" not in imp and "geojson" not in imp):
        raise InputError(f"{where}: needs a 'file'")
    if isinstance(imp.get("geojson"), dict):
        data = imp["geojson"]
        stem = Path(str(imp.get("file", "inline"))).stem
    else:
        path = Path(str(imp["file"]))
        path = path if path.is_absolute() else base_dir / path
        stem = path.stem
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"{where}: cannot read {path}: {exc}") from None
    features = data.get("features") if isinstance(data, dict) else None
    if isinstance(data, dict) and data.get("type") == "Feature":
        features = [data]
    if not isinstance(features, list):
        raise InputError(f"{where}: not a GeoJSON FeatureCollection")
    if imp.get("nonconvex") == "hull":
        notes.append(f"{where}: nonconvex: hull (the product uses convex hulls; "
                     "this check uses the footprints as drawn)")

    coords = imp.get("coordinates", "local")
    transformer = None
    if coords in ("lonlat", "crs"):
        try:
            lon0, lat0 = (float(v) for v in imp["origin_lonlat"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: origin_lonlat [lon, lat] is required") from None
        src = "EPSG:4326" if coords == "lonlat" else imp.get("crs")
        if not src:
            raise InputError(f"{where}: crs is required for coordinates: crs")
        transformer = Transformer.from_crs(src, proj_string(projection, lon0, lat0),
                                           always_xy=True)
    elif coords != "local":
        raise InputError(f"{where}: unknown coordinates {coords!r}")

    name_key, id_key = imp.get("name_property", "name"), imp.get("id_property", "osm_id")
    # Gather every ring of every feature, project them all at once, then rebuild.
    rings: list[np.ndarray] = []
    layout: list[tuple[int, list[int]]] = []  # (feature index, ring counts per polygon)
    for i, feat in enumerate(features):
        polys = polygons_of((feat or {}).get("geometry"))
        if not polys:
            continue
        counts = []
        for poly in polys:
            for ring in poly:
                arr = np.asarray(ring, float)
                if arr.ndim != 2 or arr.shape[0] < 3 or arr.shape[1] < 2:
                    raise InputError(f"{where}: feature {i} has a ring that is not a ring")
                rings.append(arr[:, :2])
            counts.append(len(poly))
        layout.append((i, counts))
    skipped = len(features) - len(layout)
    if skipped:
        notes.append(f"{where}: {skipped} feature(s) without polygons skipped")
    if not rings:
        return []
    flat = np.concatenate(rings)
    if transformer is not None:
        x, y = transformer.transform(flat[:, 0], flat[:, 1])
        flat = np.column_stack([x, y])
    if not np.all(np.isfinite(flat)):
        raise InputError(f"{where}: coordinates do not project to finite metres")
    split = np.cumsum([len(r) for r in rings])[:-1]
    local = iter(np.split(flat, split))

    solids: list[Solid] = []
    repaired = 0
    for i, counts in layout:
        feat = features[i]
        props = feat.get("properties") or {}
        fid = (props.get(id_key) if id_key else None) or props.get("@id") or feat.get("id")
        name = props.get(name_key) if name_key else None
        label = (f"{name} [{fid}]" if name and fid else str(name or fid or f"{stem}#{i}"))
        parts = []
        for n in counts:
            shell, *holes = (next(local) for _ in range(n))
            parts.append(Polygon(shell, holes))
        geom = parts[0] if len(parts) == 1 else MultiPolygon(parts)
        if not geom.is_valid:
            geom = shapely.make_valid(geom)
            geom = shapely.union_all([g for g in getattr(geom, "geoms", [geom])
                                      if g.geom_type in ("Polygon", "MultiPolygon")])
            repaired += 1
        if geom.is_empty or geom.area <= 0.0:
            notes.append(f"{where}: {label} has no area; skipped")
            continue
        base, roof = heights(props, imp, f"{where} {label}")
        solids.append(Solid(label, geom, base, roof))
    if repaired:
        notes.append(f"{where}: {repaired} invalid footprint(s) repaired with make_valid")
    return solids


def read_volumes(pvs: list[Any]) -> list[Solid]:
    """Static vertical extrusions among ``prohibited_volumes``; InputError for any other."""
    solids = []
    for i, pv in enumerate(pvs):
        where = f"prohibited_volumes[{i}]"
        if not isinstance(pv, dict):
            raise InputError(f"{where}: not a mapping")
        kind = pv.get("kind")
        label = str(pv.get("name") or f"{kind}-{i}")
        try:
            if any(float(v) != 0.0 for v in pv.get("velocity_mps") or [0.0]):
                raise InputError(f"{where} ({label}): moving volumes are not handled here")
            if kind == "prism":
                base = float(pv.get("base_z_m", 0.0))
                geom = Polygon(pv["footprint_xy_m"])
                solids.append(Solid(label, geom, base, base + float(pv["height_m"])))
            elif kind == "cylinder":
                base = float(pv.get("base_z_m", 0.0))
                h = pv.get("height_m")
                roof = math.inf if h is None else base + float(h)
                # a 512-gon around the circle: nearer than the circle by at most
                # r (1 / cos(pi / 512) - 1) = 1.9e-5 r, so on the safe side
                r = float(pv["radius_m"]) / math.cos(math.pi / 512)
                geom = shapely.Point(pv["center_xy_m"]).buffer(r, quad_segs=128)
                solids.append(Solid(label, geom, base, roof))
            elif kind == "box" and not pv.get("pitch_deg") and not pv.get("roll_deg"):
                cx, cy, cz = (float(v) for v in pv["center_m"])
                sx, sy, sz = (float(v) for v in pv["size_m"])
                yaw = math.radians(float(pv.get("yaw_deg", 0.0)))
                c, s = math.cos(yaw), math.sin(yaw)
                corners = [(cx + c * u - s * v, cy + s * u + c * v)
                           for u, v in ((-sx / 2, -sy / 2), (sx / 2, -sy / 2),
                                        (sx / 2, sy / 2), (-sx / 2, sy / 2))]
                solids.append(Solid(label, Polygon(corners), cz - sz / 2, cz + sz / 2))
            else:
                raise InputError(f"{where} ({label}): kind {kind!r} is not a vertical "
                               "extrusion; this check handles only prism, cylinder and "
                               "yaw-only box volumes")
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where} ({label}): cannot read it ({exc})") from None
    return solids


def read_path(record: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and positions (m, n x 3) of the flown path."""
    flown = record.get("flown")
    if not isinstance(flown, dict):
        raise InputError("episode record has no 'flown' object")
    try:
        cols = [np.asarray(flown[k], float) for k in ("t", "xc", "yc", "zc")]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"episode 'flown' lacks numeric t/xc/yc/zc ({exc})") from None
    n = len(cols[0])
    if n == 0 or any(c.ndim != 1 or len(c) != n for c in cols):
        raise InputError("episode 'flown' t/xc/yc/zc must be equal-length, non-empty lists")
    if not all(np.all(np.isfinite(c)) for c in cols):
        raise InputError("episode 'flown' holds non-finite values")
    return cols[0], np.column_stack(cols[1:])


def chord_points(t: np.ndarray, xyz: np.ndarray, piece_m: float = PIECE_M) -> Path3:
    """Points along the chords between samples, at most ``piece_m`` apart."""
    n = len(t)
    if n == 1:
        return Path3(t, xyz, t.copy(), xyz.copy(), np.zeros(1))
    seg = np.diff(xyz, axis=0)
    length = np.linalg.norm(seg, axis=1)
    k = np.maximum(1, np.ceil(length / piece_m)).astype(int)
    h = length / k
    chord = np.repeat(np.arange(n - 1), k)
    starts = np.cumsum(k) - k
    frac = (np.arange(k.sum()) - np.repeat(starts, k)) / np.repeat(k, k)
    pts = np.vstack([xyz[chord] + frac[:, None] * seg[chord], xyz[-1:]])
    pts_t = np.append(t[chord] + frac * np.diff(t)[chord], t[-1])
    # half the longest piece touching each point
    half = np.append(np.repeat(h, k), h[-1]) / 2.0
    half[starts[1:]] = np.maximum(h[1:], h[:-1]) / 2.0
    return Path3(t, xyz, pts_t, pts, half)


# --- measuring -----------------------------------------------------------------------------

def measure(solids: list[Solid], path: Path3, margin: float) -> dict[str, Any]:
    """Least distances from the path's chord points to the solids."""
    search = margin + SEARCH_EXTRA_M
    zlo, zhi = path.pts[:, 2].min(), path.pts[:, 2].max()
    near_z = [i for i, s in enumerate(solids) if s.roof > zlo - search and s.base < zhi + search]
    result: dict[str, Any] = {"search_m": search, "buildings_in_altitude_band": len(near_z)}
    empty = {"buildings_measured": 0, "nearest": [], "min_m": None,
             "lower_bound_m": search - float(path.half_piece.max())}
    if not near_z:
        return result | empty
    geoms = np.array([solids[i].geom for i in near_z], dtype=object)
    tree = shapely.STRtree(geoms)
    line = (shapely.LineString(path.pts[:, :2]) if len(path.pts) > 1
            else shapely.Point(path.pts[0, :2]))
    cand = tree.query(line, predicate="dwithin", distance=search)
    if len(cand) == 0:
        return result | empty
    sub = shapely.STRtree(geoms[cand])
    pxy = shapely.points(path.pts[:, :2])
    ip, jc = sub.query(pxy, predicate="dwithin", distance=search)
    if len(ip) == 0:
        return result | empty
    j = np.asarray(cand)[jc]
    g = geoms[j]
    base = np.array([solids[near_z[k]].base for k in j])
    roof = np.array([solids[near_z[k]].roof for k in j])
    z = path.pts[ip, 2]
    dxy = shapely.distance(g, pxy[ip])
    dz = np.maximum.reduce([base - z, z - roof, np.zeros_like(z)])
    d = np.hypot(dxy, dz)
    inside = (dxy == 0.0) & (dz == 0.0)
    if inside.any():
        wall = shapely.distance(shapely.boundary(g[inside]), pxy[ip[inside]])
        d[inside] = -np.minimum.reduce([wall, z[inside] - base[inside], roof[inside] - z[inside]])

    # per point: least distance (points with no building within `search` are > search away)
    per_point = np.full(len(path.pts), search)
    np.minimum.at(per_point, ip, d)
    lower = per_point - path.half_piece
    # per building: least distance and where
    order = np.lexsort((d, j))
    first = order[np.r_[True, j[order][1:] != j[order][:-1]]]
    first = first[np.argsort(d[first])]
    nearest = []
    for r in first[:NEAREST_SHOWN]:
        s = solids[near_z[j[r]]]
        nearest.append({"building": s.label, "min_m": float(d[r]), "t_s": float(path.pts_t[ip[r]]),
                        "roof_m": s.roof if math.isfinite(s.roof) else None, "base_m": s.base,
                        "at_m": [float(v) for v in path.pts[ip[r]]]})
    best = int(np.argmin(per_point))
    return result | {
        "buildings_measured": int(len(first)),
        "nearest": nearest,
        "min_m": float(per_point[best]) if per_point[best] < search else None,
        "min_t_s": float(path.pts_t[best]),
        "min_building": nearest[0]["building"] if per_point[best] < search else None,
        "lower_bound_m": float(lower.min()),
    }


def check(record: dict[str, Any], scenario: dict[str, Any], scenario_dir: Path,
          projection: str) -> dict[str, Any]:
    """The whole check for one projection, as a JSON-able dict."""
    t0 = time.perf_counter()
    margin = (record.get("safety") or {}).get("margin_m")
    if not isinstance(margin, int | float) or not math.isfinite(margin) or margin < 0:
        raise InputError("episode record has no valid safety.margin_m")
    t, xyz = read_path(record)
    notes: list[str] = []
    imports = scenario.get("footprints") or []
    if not isinstance(imports, list):
        raise InputError("scenario 'footprints' must be a list")
    solids: list[Solid] = []
    origins = []
    for i, imp in enumerate(imports):
        solids += read_footprints(imp, f"footprints[{i}]", scenario_dir, projection, notes)
        if isinstance(imp, dict) and imp.get("origin_lonlat") is not None:
            origins.append(list(imp["origin_lonlat"]))
    pvs = read_volumes(scenario.get("prohibited_volumes") or [])
    if any(isinstance(pv, dict) and pv.get("kind") == "cylinder"
           for pv in scenario.get("prohibited_volumes") or []):
        notes.append("cylinders are measured as 512-gons circumscribing the circle")
    t_read = time.perf_counter() - t0
    path = chord_points(t, xyz)
    found = measure(solids + pvs, path, float(margin))
    t_all = time.perf_counter() - t0
    return {
        "projection": projection if origins else "none (local coordinates)",
        "proj": [proj_string(projection, o[0], o[1]) for o in origins],
        "buildings_read": len(solids),
        "volumes_read": len(pvs),
        "samples": len(t),
        "chord_points": len(path.pts),
        "longest_piece_m": float(2 * path.half_piece.max()),
        "path_z_m": [float(xyz[:, 2].min()), float(xyz[:, 2].max())],
        "margin_m": float(margin),
        **found,
        "notes": notes,
        "seconds": {"read": round(t_read, 3), "total": round(t_all, 3)},
    }


def verdict(res: dict[str, Any]) -> tuple[bool, str]:
    """Pass/fail and the verdict line (judged on the sound lower bound)."""
    margin = res["margin_m"]
    if res["lower_bound_m"] >= margin:
        return True, f"PASS: the flown path keeps >= {margin:g} m"
    if res["min_m"] is None:  # cannot happen: search > margin
        return False, "FAIL: no building within the search distance yet bound below margin"
    return False, (f"FAIL: {res['min_m']:.3f} m (lower bound {res['lower_bound_m']:.3f} m) "
                   f"< {margin:g} m from {res['min_building']} at t = {res['min_t_s']:.2f} s")


def text_report(name: str, res: dict[str, Any], claim: dict[str, Any] | None,
                claim_of: str) -> str:
    """Plain-text report of one projection's check."""
    lines = [f"scenario: {name}",
             f"projection: {res['projection']}" + (f"  ({res['proj'][0]})" if res["proj"] else ""),
             f"buildings read: {res['buildings_read']}"
             + (f" (+ {res['volumes_read']} prohibited volumes)" if res["volumes_read"] else ""),
             f"path: {res['samples']} samples, {res['chord_points']} chord points "
             f"(pieces <= {res['longest_piece_m']:.3f} m), z {res['path_z_m'][0]:.1f} to "
             f"{res['path_z_m'][1]:.1f} m",
             f"measured: {res['buildings_measured']} buildings within {res['search_m']:.1f} m "
             f"(of {res['buildings_in_altitude_band']} in the altitude band)",
             f"nearest {len(res['nearest'])} buildings:",
             f"  {'min m':>9}  {'t s':>7}  {'roof m':>7}  building"]
    for b in res["nearest"]:
        roof = "inf" if b["roof_m"] is None else f"{b['roof_m']:.1f}"
        lines.append(f"  {b['min_m']:9.3f}  {b['t_s']:7.2f}  {roof:>7}  {b['building']}")
    raw = "none within search" if res["min_m"] is None else f"{res['min_m']:.3f} m"
    lines += [f"minimum: {raw} (raw, over chord points); lower bound {res['lower_bound_m']:.3f} m",
              f"margin asked: {res['margin_m']:g} m"]
    if claim:
        lines.append(f"the record's own figure (for {claim_of}; not used here): "
                     f"{claim.get('min_m')} m from {claim.get('pv')} at t = {claim.get('t_s')} s")
    lines += [f"note: {n}" for n in res["notes"]]
    lines.append(f"time: {res['seconds']['total']:.2f} s (reading {res['seconds']['read']:.2f} s)")
    lines.append(verdict(res)[1])
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episode", type=Path, help="episode.json written by avoidopt simulate")
    ap.add_argument("scenario", type=Path, help="the scenario YAML")
    ap.add_argument("--json", action="store_true", help="print a JSON object")
    ap.add_argument("--projection", choices=("aeqd", "tmerc", "both"), default="aeqd",
                    help="lon/lat to local metres (default aeqd); both: run and compare")
    args = ap.parse_args(argv)
    try:
        try:
            record = json.loads(args.episode.read_text(encoding="utf-8"))
            scenario = yaml.safe_load(args.scenario.read_text(encoding="utf-8"))
        except (OSError, ValueError, yaml.YAMLError) as exc:
            raise InputError(f"cannot read input: {exc}") from None
        if not isinstance(record, dict) or not isinstance(scenario, dict):
            raise InputError("the episode record and the scenario must be mappings")
        kinds = ("aeqd", "tmerc") if args.projection == "both" else (args.projection,)
        runs = {k: check(record, scenario, args.scenario.resolve().parent, k) for k in kinds}
    except InputError as exc:
        print(f"bad input: {exc}", file=sys.stderr)
        return 2
    name = str(scenario.get("name") or args.scenario.stem)
    claim = record.get("clearance") if isinstance(record.get("clearance"), dict) else None
    verdicts = {k: verdict(r) for k, r in runs.items()}
    ok = all(v[0] for v in verdicts.values())
    if args.json:
        out: dict[str, Any] = {"scenario": name, "source": str(args.scenario),
                               "episode": str(args.episode)}
        for k, r in runs.items():
            r["pass"], r["verdict"] = verdicts[k]
        if len(runs) == 1:
            out |= next(iter(runs.values()))
        else:
            out["runs"] = runs
            out["pass"] = ok
            out["difference_m"] = _difference(runs)
        out["record_claim"] = claim
        print(json.dumps(out, indent=2))
    else:
        claim_of = str((record.get("scenario") or {}).get("name", "its scenario"))
        print("\n\n".join(text_report(name, r, claim, claim_of) for r in runs.values()))
        if len(runs) > 1:
            diff = _difference(runs)
            dmin = "n/a" if diff["min_m"] is None else f"{diff['min_m']:+.6f} m"
            print(f"\naeqd - tmerc: minimum {dmin}, lower bound "
                  f"{diff['lower_bound_m']:+.6f} m")
    return 0 if ok else 1


def _difference(runs: dict[str, dict[str, Any]]) -> dict[str, float | None]:
    """The figures of aeqd minus those of tmerc."""
    a, b = runs["aeqd"], runs["tmerc"]
    mins = None if a["min_m"] is None or b["min_m"] is None else a["min_m"] - b["min_m"]
    return {"min_m": mins, "lower_bound_m": a["lower_bound_m"] - b["lower_bound_m"]}


if __name__ == "__main__":
    sys.exit(main())
