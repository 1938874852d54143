"""Building footprints from GeoJSON: each polygon becomes an extruded convex prism.

Coordinates are local metres, or WGS84 longitude/latitude projected onto the tangent
plane at a stated origin (east, north; the ellipsoid's meridian and prime-vertical radii
at the origin, good to centimetres over a few kilometres). A non-convex footprint is
replaced by its convex hull, with a warning, or refused.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.errors import Problem, ShapeError
from avoidopt.scenario.schema import FootprintImport
from avoidopt.shapes import CanonicalPV, Polytope

WGS84_A_M = 6378137.0
"""WGS84 semi-major axis (m)."""
WGS84_E2 = 6.69437999014e-3
"""WGS84 first eccentricity squared."""


def lonlat_to_local(lonlat: np.ndarray, origin_lonlat: np.ndarray) -> np.ndarray:
    """Longitude/latitude (deg, n x 2) to east/north metres on the tangent plane at the origin."""
    lon0, lat0 = np.radians(origin_lonlat)
    s = np.sin(lat0)
    w = np.sqrt(1.0 - WGS84_E2 * s * s)
    n_radius = WGS84_A_M / w  # prime vertical
    m_radius = WGS84_A_M * (1.0 - WGS84_E2) / w**3  # meridian
    d = np.radians(np.asarray(lonlat, float)) - [lon0, lat0]
    return np.column_stack([n_radius * np.cos(lat0) * d[:, 0], m_radius * d[:, 1]])


def _polygons(geometry: Any) -> list[list[list[float]]]:
    """Exterior rings of a Polygon or MultiPolygon geometry."""
    if not isinstance(geometry, dict):
        raise ValueError("feature has no geometry")
    kind, coords = geometry.get("type"), geometry.get("coordinates")
    if kind == "Polygon":
        return [coords[0]]
    if kind == "MultiPolygon":
        return [poly[0] for poly in coords]
    raise ValueError(f"geometry type {kind!r} is not a Polygon or MultiPolygon")


def _convex_footprint(ring: np.ndarray) -> tuple[np.ndarray, bool]:
    """The ring's vertices in hull order, and whether the ring was convex."""
    # SciPy on first use: reading a scenario imports none of it
    from scipy.spatial import ConvexHull, QhullError

    if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    if len(ring) < 3:
        raise ValueError(f"footprint has {len(ring)} distinct vertices, needs 3")
    try:
        hull = ConvexHull(ring)
    except QhullError:
        raise ValueError("footprint is degenerate (collinear points)") from None
    # convex: every vertex is a hull vertex (collinear extras aside, which the hull drops)
    on_hull = set(hull.vertices.tolist())
    a, b = np.roll(ring, -1, 0) - ring, ring - np.roll(ring, 1, 0)
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    convex = all(i in on_hull or abs(cross[i]) < 1e-9 * np.ptp(ring) ** 2
                 for i in range(len(ring)))
    return ring[hull.vertices], convex


def import_footprints(spec: FootprintImport, where: str, file: str, base_dir: Path | None,
                      taken: set[str]) -> tuple[list[CanonicalPV], list[Problem], list[Problem]]:
    """PVs from one footprint import.

    Args:
        spec: The import settings.
        where: Key path of the import in the scenario (``footprints[0]``).
        file: Scenario file, for problems.
        base_dir: Folder relative file names are resolved from.
        taken: PV names already used (extended with the new ones).

    Returns:
        ``(pvs, problems, warnings)``.
    """
    prisms, problems, warnings = _prisms(spec, where, file, base_dir, taken)
    pvs = []
    for name, footprint, base, height, at in prisms:
        try:
            pvs.append(Polytope.extruded(footprint, base, height).canonical(name))
            taken.add(name)
        except (ValueError, ShapeError, IndexError) as exc:
            problems.append(Problem(file, at, str(exc)))
    return pvs, problems, warnings


def footprint_prisms(spec: FootprintImport, base_dir: Path | None
                     ) -> list[tuple[str, np.ndarray, float, float]]:
    """The buildings of a (valid) footprint import, as plain numbers.

    Each is ``(name, footprint_xy_m, base_z_m, height_m)``, the footprint convex (n x 2,
    m, local tangent-plane coordinates).
    """
    prisms, _, _ = _prisms(spec, "footprints", "<scenario>", base_dir, set())
    return [(name, xy, base, h) for name, xy, base, h, _ in prisms]


def geojson_path(file: str, base_dir: Path | None) -> Path:
    """Where a footprint import's ``file`` is: relative paths are from ``base_dir``."""
    path = Path(file)
    return base_dir / path if not path.is_absolute() and base_dir is not None else path


def _prisms(spec: FootprintImport, where: str, file: str, base_dir: Path | None,
            taken: set[str]) -> tuple[list, list[Problem], list[Problem]]:
    """Convex footprints of one import: ``(name, xy, base, height, key path)`` each."""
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
    out, problems, warnings = [], [], []
    new: set[str] = set()
    for i, feat in enumerate(features):
        at = f"{where}: {path.name} feature {i}"
        props = (feat.get("properties") if isinstance(feat, dict) else None) or {}
        try:
            height = float(props[spec.height_property])
            base = float(props.get(spec.base_property, 0.0)) if spec.base_property else 0.0
            rings = _polygons(feat.get("geometry") if isinstance(feat, dict) else None)
        except KeyError:
            problems.append(Problem(file, at, f"no height property {spec.height_property!r}"))
            continue
        except (TypeError, ValueError, IndexError) as exc:
            problems.append(Problem(file, at, str(exc) or type(exc).__name__))
            continue
        if not (np.isfinite(height) and height > 0 and np.isfinite(base)):
            problems.append(Problem(file, at, f"height must be finite and > 0, got {height}"))
            continue
        label = props.get(spec.name_property) if spec.name_property else None
        for k, ring in enumerate(rings):
            name = str(label) if label else f"{path.stem}-{i}"
            name = name if len(rings) == 1 else f"{name}-{k}"
            if name in taken or name in new:
                problems.append(Problem(file, at, f"duplicate PV name {name!r}"))
                continue
            try:
                xy = np.asarray(ring, float)[:, :2]
                if not np.all(np.isfinite(xy)):
                    raise ValueError("coordinates must be finite")
                if spec.coordinates == "lonlat":
                    xy = lonlat_to_local(xy, np.asarray(spec.origin_lonlat, float))
                footprint, convex = _convex_footprint(xy)
                if not convex:
                    if spec.nonconvex == "error":
                        raise ValueError("footprint is not convex")
                    warnings.append(Problem(file, at, f"footprint of {name!r} is not convex: "
                                                      "its convex hull is used"))
                out.append((name, footprint, base, height, at))
                new.add(name)
            except (ValueError, ShapeError, IndexError) as exc:
                problems.append(Problem(file, at, str(exc)))
    return out, problems, warnings
