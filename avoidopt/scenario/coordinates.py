"""Footprint coordinates: longitude/latitude (or any CRS) onto the local plane, and checks.

The local plane of a ``lonlat`` or ``crs`` import is the azimuthal equidistant projection
at its ``origin_lonlat`` on WGS84 (pyproj's ``aeqd``): every point keeps its geodesic
distance and bearing from the origin, so a building 30 km out is where it stands (a flat
tangent plane, meridian and prime-vertical radii at the origin, put it d^2 tan(lat0) / (2 R)
off: 100 m at 30 km from a London origin). A ``crs`` file goes straight from its CRS to
that plane in one pyproj transformer (made once per CRS and origin).

Each check refuses with a :class:`CoordinateError` whose remedy is shared by every feature
of an import made the same mistake, so that the loader reports them in one line.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from avoidopt.scenario.fields import MAX_LENGTH_M
from avoidopt.scenario.volumes import FootprintImport

MIN_FOOTPRINT_AREA_M2 = 1e-4
"""Smallest footprint (m^2, all its polygons together) taken for a building: 1 cm by 1 cm.
No building is smaller; a footprint in degrees read as metres is (a building 1 km wide
spans 0.01 deg: 1e-4 "m^2"), and one in projected metres read as ``crs`` degrees too."""
DEGREES_AS_METRES_MAX_AREA_M2 = 1.0
"""A ``local`` import is refused as degrees declared metres when every coordinate of it lies
within [-180, 180] x [-90, 90] and its largest footprint (all its polygons together) is
under this (m^2): a site 0.02 deg wide read as metres is a 2 cm building, no real import is
only buildings under a square metre near its origin."""
MAX_FROM_ORIGIN_M = 100e3
"""Farthest a ``lonlat`` or ``crs`` footprint may lie from ``origin_lonlat`` (m), beyond any
scene an avoidance horizon spans (a B767 flies 4 km in 30 s). Farther: a wrong origin
(longitude and latitude swapped, another city's)."""
PROJECTED_METRES = ("these look like projected metres, not degrees: use `coordinates: crs` "
                    "with the file's EPSG code (e.g. crs: EPSG:3857)")
"""Remedy for ``lonlat`` values no longitude/latitude can be."""
DEGREES = "these look like degrees, not metres: use `coordinates: lonlat` with an `origin_lonlat`"
"""Remedy for ``local`` values that are longitude/latitude."""


class CoordinateError(ValueError):
    """Coordinates in the wrong units or place: one line per import names every feature.

    ``remedy`` is what the features share (their problems are grouped by it); the message
    adds the first feature's numbers.
    """

    def __init__(self, detail: str, remedy: str) -> None:
        super().__init__(f"{detail}: {remedy}")
        self.remedy = remedy


@functools.lru_cache(maxsize=16)
def _to_plane(source: str, lon0: float, lat0: float) -> Any:
    """The pyproj transformer from ``source`` (x, y order) to the aeqd plane at the origin.

    Raises:
        CoordinateError: For a CRS pyproj does not know.
    """
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError, ProjError

    plane = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +datum=WGS84 "
                           "+units=m +no_defs")
    try:
        return Transformer.from_crs(source, plane, always_xy=True)
    except (ProjError, CRSError) as exc:
        raise CoordinateError(f"crs {source!r} is unknown to pyproj ({exc})",
                              "give an EPSG code (EPSG:32632) or a PROJ string") from None


def to_local(xy: np.ndarray, source: str, origin_lonlat: Any) -> np.ndarray:
    """Positions (n x 2) in CRS ``source`` to east/north metres on the aeqd plane at the origin.

    ``source`` is ``EPSG:4326`` for longitude/latitude (deg, longitude first). Longitudes
    are taken modulo 360: a footprint at -179.995 deg seen from an origin at 179.99 deg lies
    0.015 deg (1.67 km) east, and 0-360 data lands where -180-180 data does.

    Raises:
        CoordinateError: For a CRS pyproj does not know.
    """
    lon0, lat0 = (float(v) for v in origin_lonlat)
    xy = np.asarray(xy, float)
    x, y = _to_plane(str(source), lon0, lat0).transform(xy[:, 0], xy[:, 1])
    return np.column_stack([x, y])


def lonlat_to_local(lonlat: np.ndarray, origin_lonlat: np.ndarray) -> np.ndarray:
    """Longitude/latitude (deg, n x 2) to east/north metres: :func:`to_local` from WGS84."""
    return to_local(lonlat, "EPSG:4326", origin_lonlat)


def check_lonlat(lonlat: np.ndarray) -> None:
    """Refuse positions (n x 2) that are no WGS84 longitude/latitude (deg).

    Longitudes within [-180, 360] (0-360 data wraps), latitudes within [-90, 90]. A value
    beyond 360 is projected metres (EPSG:3857 puts London at y = 6.7e6).

    Raises:
        CoordinateError: Naming the first bad position and the remedy.
    """
    lo, hi = lonlat.min(axis=0), lonlat.max(axis=0)
    if lo[0] >= -180.0 and hi[0] <= 360.0 and lo[1] >= -90.0 and hi[1] <= 90.0:
        return  # the common case, in two numpy calls (1,492 footprints: 10 ms)
    lon, lat = lonlat[:, 0], lonlat[:, 1]
    big = np.abs(lonlat).max(axis=1) > 360.0
    if big.any():
        x, y = lonlat[np.argmax(big)]
        raise CoordinateError(f"({x:.6g}, {y:.6g}) is no longitude/latitude", PROJECTED_METRES)
    if np.any(np.abs(lat) > 90.0):
        bad = float(lat[np.argmax(np.abs(lat) > 90.0)])
        raise CoordinateError(f"latitude {bad:g} is beyond +-90 deg", "GeoJSON positions "
                              f"are [longitude, latitude]; if they are metres, {PROJECTED_METRES}")
    if np.any(lon < -180.0):
        raise CoordinateError(f"longitude {float(lon.min()):g} is below -180 deg",
                              "write longitudes within [-180, 360]")


def check_local(xy: np.ndarray, area_m2: float, spec: FootprintImport) -> None:
    """Refuse a footprint (corners n x 2, m; area m^2) no building can be, or out of bounds.

    Beyond :data:`~avoidopt.scenario.fields.MAX_LENGTH_M` (as every PV), beyond
    :data:`MAX_FROM_ORIGIN_M` of the origin (``lonlat``, ``crs``), or smaller than
    :data:`MIN_FOOTPRINT_AREA_M2` (degrees taken for metres).

    Raises:
        CoordinateError: Naming the remedy.
    """
    far = np.abs(xy).max(axis=1)
    if far.max() > MAX_LENGTH_M:
        x, y = xy[np.argmax(far)]
        raise CoordinateError(f"a corner at ({x:.6g}, {y:.6g}) m", f"beyond the "
                              f"{MAX_LENGTH_M:g} m any prohibited volume may reach")
    if spec.coordinates != "local" and far.max() > MAX_FROM_ORIGIN_M / np.sqrt(2.0):
        d = float(np.hypot(xy[:, 0], xy[:, 1]).max())
        if d > MAX_FROM_ORIGIN_M:
            raise CoordinateError(f"a corner {d / 1e3:.0f} km from origin_lonlat", "farther "
                                  f"than {MAX_FROM_ORIGIN_M / 1e3:g} km; is origin_lonlat "
                                  "[longitude, latitude], near the buildings?")
    if area_m2 < MIN_FOOTPRINT_AREA_M2:
        looks_lonlat = bool(np.all(np.abs(xy[:, 0]) <= 180) and np.all(np.abs(xy[:, 1]) <= 90))
        if spec.coordinates == "local" and looks_lonlat:
            raise CoordinateError(f"a footprint of {area_m2:.3g} m^2, below "
                                  f"{MIN_FOOTPRINT_AREA_M2:g} m^2", DEGREES)
        if spec.coordinates == "crs":
            remedy = (f"no building is that small; if the file is in degrees, not {spec.crs}, "
                      "use `coordinates: lonlat`")
        else:
            remedy = "no building is that small"
        raise CoordinateError(f"a footprint of {area_m2:.3g} m^2",
                              f"below {MIN_FOOTPRINT_AREA_M2:g} m^2: {remedy}")


def check_local_import(lo: np.ndarray, hi: np.ndarray, largest_m2: float) -> None:
    """Refuse a ``local`` import that is degrees: see :data:`DEGREES_AS_METRES_MAX_AREA_M2`.

    ``lo``, ``hi``: the least and greatest x, y of all its footprints; ``largest_m2``: the
    area of its largest footprint.

    Raises:
        CoordinateError: Naming the remedy.
    """
    if (largest_m2 < DEGREES_AS_METRES_MAX_AREA_M2 and lo[0] >= -180.0 and hi[0] <= 180.0
            and lo[1] >= -90.0 and hi[1] <= 90.0):
        raise CoordinateError(
            f"every corner within [-180, 180] x [-90, 90] and every footprint under "
            f"{DEGREES_AS_METRES_MAX_AREA_M2:g} m^2 (the largest {largest_m2:.3g} m^2)", DEGREES)
