"""Footprint coordinates: longitude/latitude onto the tangent plane, and checks at the boundary.

Each check refuses with a :class:`CoordinateError` whose remedy is shared by every feature
of an import made the same mistake, so that the loader reports them in one line.
"""

from __future__ import annotations

import numpy as np

from avoidopt.scenario.fields import MAX_LENGTH_M
from avoidopt.scenario.volumes import FootprintImport

WGS84_A_M = 6378137.0
"""WGS84 semi-major axis (m)."""
WGS84_E2 = 6.69437999014e-3
"""WGS84 first eccentricity squared."""
MIN_FOOTPRINT_AREA_M2 = 1e-4
"""Smallest footprint (m^2, all its polygons together) taken for a building: 1 cm by 1 cm.
No building is smaller; a footprint in degrees read as metres is (a building 1 km wide
spans 0.01 deg: 1e-4 "m^2"), and one in projected metres read as ``crs`` degrees too."""
MAX_FROM_ORIGIN_M = 100e3
"""Farthest a ``lonlat`` or ``crs`` footprint may lie from ``origin_lonlat`` (m). The tangent
plane is a flat-earth map: it departs from a true azimuthal projection by about
d^2 tan(lat) / (2 R), 11 m at 10 km from a London origin, a kilometre at 100 km, beyond any
scene an avoidance horizon spans (a B767 flies 4 km in 30 s). Farther: a wrong origin
(longitude and latitude swapped, another city's)."""
PROJECTED_METRES = ("these look like projected metres, not degrees: use `coordinates: crs` "
                    "with the file's EPSG code (e.g. crs: EPSG:3857)")
"""Remedy for ``lonlat`` values no longitude/latitude can be."""


class CoordinateError(ValueError):
    """Coordinates in the wrong units or place: one line per import names every feature.

    ``remedy`` is what the features share (their problems are grouped by it); the message
    adds the first feature's numbers.
    """

    def __init__(self, detail: str, remedy: str) -> None:
        super().__init__(f"{detail}: {remedy}")
        self.remedy = remedy


def lonlat_to_local(lonlat: np.ndarray, origin_lonlat: np.ndarray) -> np.ndarray:
    """Longitude/latitude (deg, n x 2) to east/north metres on the tangent plane at the origin.

    The longitude difference is wrapped into [-180, 180) deg: a footprint at -179.995 deg
    seen from an origin at 179.99 deg lies 0.015 deg east, not 359.985 deg west.
    """
    lon0, lat0 = np.radians(origin_lonlat)
    s = np.sin(lat0)
    w = np.sqrt(1.0 - WGS84_E2 * s * s)
    n_radius = WGS84_A_M / w  # prime vertical
    m_radius = WGS84_A_M * (1.0 - WGS84_E2) / w**3  # meridian
    d = np.radians(np.asarray(lonlat, float)) - [lon0, lat0]
    # wrapped only where it must be: elsewhere bit for bit as ever (a footprint's split into
    # convex pieces hangs on its near-collinear corners to the last bit)
    dlon = d[:, 0]
    if len(dlon) and (dlon.min() < -np.pi or dlon.max() >= np.pi):
        out = (dlon < -np.pi) | (dlon >= np.pi)
        dlon = np.where(out, np.mod(dlon + np.pi, 2.0 * np.pi) - np.pi, dlon)
    return np.column_stack([n_radius * np.cos(lat0) * dlon, m_radius * d[:, 1]])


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
            remedy = ("these look like degrees, not metres: use `coordinates: lonlat` with "
                      "an `origin_lonlat`")
        elif spec.coordinates == "crs":
            remedy = (f"no building is that small; if the file is in degrees, not {spec.crs}, "
                      "use `coordinates: lonlat`")
        else:
            remedy = "no building is that small"
        raise CoordinateError(f"a footprint of {area_m2:.3g} m^2",
                              f"below {MIN_FOOTPRINT_AREA_M2:g} m^2: {remedy}")
