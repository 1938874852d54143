"""Prohibited volumes in a scenario: a spec per kind (their union PVSpec), footprint imports."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from avoidopt.scenario.fields import (
    MAX_SPEED_MPS,
    Coord,
    Frozen,
    Length,
    PositiveVec3,
    Vec2,
    Vec3,
)
from avoidopt.shapes import Box, Cylinder, NormBall, Polytope, rotation
from avoidopt.shapes.capsule import Capsule


class _PVBase(Frozen):
    name: str | None = None
    """Unique name; default ``<kind>-<index>``."""
    velocity_mps: Annotated[list[Annotated[float, Field(ge=-MAX_SPEED_MPS, le=MAX_SPEED_MPS)]],
                            Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0])
    """Constant velocity of the PV (m/s)."""


class _Rotated(Frozen):
    yaw_deg: float = 0.0
    """Rotation about z (deg), applied last."""
    pitch_deg: float = 0.0
    """Rotation about y (deg)."""
    roll_deg: float = 0.0
    """Rotation about x (deg), applied first."""

    def rotation(self) -> np.ndarray:
        """Body-to-world rotation matrix."""
        return rotation(math.radians(self.yaw_deg), math.radians(self.pitch_deg),
                        math.radians(self.roll_deg))


class HemisphereSpec(_PVBase):
    """A ball of ``radius_m`` centred on the ground; the ground bound covers its lower half."""

    kind: Literal["hemisphere"]
    """Shape kind."""
    center_m: Vec3
    """Centre (m), normally with z = 0."""
    radius_m: Length
    """Radius (m)."""

    def shape(self) -> NormBall:
        """The shape object."""
        return NormBall(np.array(self.center_m), np.full(3, self.radius_m), 2.0, kind="hemisphere")


P_MAX = 64.0
"""Largest finite norm order of a ball: |d / r|^p overflows a double for p much larger."""


class BallSpec(_PVBase, _Rotated):
    """A p-norm ball ``||diag(1/radii) R^T (p - c)||_p <= 1`` (p = 1, 2, inf or any p > 1)."""

    kind: Literal["ball"]
    """Shape kind."""
    center_m: Vec3
    """Centre (m)."""
    radius_m: Length | None = None
    """Radius (m) for a round ball; give this or ``radii_m``."""
    radii_m: PositiveVec3 | None = None
    """Semi-axes along the body axes (m)."""
    p: float | Literal["inf"] = 2.0
    """Norm order: 1, 2, "inf" or any number > 1."""

    @model_validator(mode="after")
    def _one_size(self) -> BallSpec:
        if (self.radius_m is None) == (self.radii_m is None):
            raise ValueError("give exactly one of radius_m and radii_m")
        if self.p != "inf" and self.p < 1:
            raise ValueError("p must be >= 1 or 'inf'")
        if self.p != "inf" and self.p > P_MAX:
            raise ValueError(f"p above {P_MAX:g} is refused (its gauges overflow far from the "
                             f"ball): use p: inf, a box, within 2 % of p = {P_MAX:g}")
        return self

    def shape(self) -> NormBall:
        """The shape object."""
        radii = np.full(3, self.radius_m) if self.radii_m is None else np.array(self.radii_m)
        p = np.inf if self.p == "inf" else float(self.p)
        return NormBall(np.array(self.center_m), radii, p, self.rotation(), kind="ball")


class EllipsoidSpec(_PVBase, _Rotated):
    """An ellipsoid with semi-axes ``semi_axes_m`` along its rotated body axes."""

    kind: Literal["ellipsoid"]
    """Shape kind."""
    center_m: Vec3
    """Centre (m)."""
    semi_axes_m: PositiveVec3
    """Semi-axes (m)."""

    def shape(self) -> NormBall:
        """The shape object."""
        return NormBall(np.array(self.center_m), np.array(self.semi_axes_m), 2.0, self.rotation(),
                        kind="ellipsoid")


class BoxSpec(_PVBase, _Rotated):
    """A rotated box of full edge lengths ``size_m``."""

    kind: Literal["box"]
    """Shape kind."""
    center_m: Vec3
    """Centre (m)."""
    size_m: PositiveVec3
    """Edge lengths along the body axes (m)."""

    def shape(self) -> Box:
        """The shape object."""
        return Box(np.array(self.center_m), np.array(self.size_m), self.rotation())


class PolytopeSpec(_PVBase, _Rotated):
    """A convex polytope from halfspaces ``A p <= b`` or from vertices (convex hull)."""

    kind: Literal["polytope"]
    """Shape kind."""
    A: list[Vec3] | None = None
    """Halfspace normals, one row per face."""
    b: list[Coord] | None = None
    """Halfspace offsets (m)."""
    center_m: Vec3 | None = None
    """Interior point for ``A``/``b`` (m); default the Chebyshev centre."""
    vertices_m: list[Vec3] | None = None
    """Vertices (m); every one must lie on the convex hull."""

    @model_validator(mode="after")
    def _one_form(self) -> PolytopeSpec:
        halfspaces = self.A is not None or self.b is not None
        if halfspaces == (self.vertices_m is not None):
            raise ValueError("give either A and b, or vertices_m")
        if halfspaces and (self.A is None or self.b is None):
            raise ValueError("A and b must be given together")
        return self

    def shape(self) -> Polytope:
        """The shape object."""
        R = self.rotation()
        if self.vertices_m is not None:
            V = np.array(self.vertices_m, dtype=float).reshape(-1, 3)
            if len(V):  # rotate about the vertices' mean (none: from_vertices says so)
                c = V.mean(axis=0)
                V = c + (V - c) @ R.T
            return Polytope.from_vertices(V)
        has_rotation = any((self.yaw_deg, self.pitch_deg, self.roll_deg))
        return Polytope.from_halfspaces(self.A, self.b, self.center_m, R if has_rotation else None)


class CylinderSpec(_PVBase):
    """A vertical circular cylinder: infinite height when ``height_m`` is omitted."""

    kind: Literal["cylinder"]
    """Shape kind."""
    center_xy_m: Vec2
    """Axis position (m)."""
    radius_m: Length
    """Radius (m)."""
    base_z_m: Coord = 0.0
    """Altitude of the bottom face (m)."""
    height_m: Length | None = None
    """Height (m); omitted for an infinite-height cylinder."""

    def shape(self) -> Cylinder:
        """The shape object."""
        return Cylinder(np.array(self.center_xy_m), self.radius_m, self.base_z_m, self.height_m)


class PrismSpec(_PVBase):
    """A building: a convex footprint extruded from ``base_z_m`` to ``base_z_m + height_m``."""

    kind: Literal["prism"]
    """Shape kind."""
    footprint_xy_m: list[Vec2] = Field(min_length=3)
    """Footprint polygon vertices (m), convex."""
    base_z_m: Coord = 0.0
    """Altitude of the base (m)."""
    height_m: Length
    """Height (m)."""

    def shape(self) -> Polytope:
        """The shape object."""
        return Polytope.extruded(self.footprint_xy_m, self.base_z_m, self.height_m)


class FootprintImport(Frozen):
    """Buildings from a GeoJSON file of footprints (OpenStreetMap's tags by default).

    Each polygon (holes honoured) is split into convex pieces that cover it exactly, and
    each piece becomes a prism from the base to the roof.
    """

    file: str
    """GeoJSON file (FeatureCollection of Polygon / MultiPolygon features), relative to the
    scenario; its stem names the PVs whose feature has no name."""
    geojson: dict[str, Any] | None = None
    """The FeatureCollection itself: when given, ``file`` is not read, only named (a
    scenario made portable carries its footprints this way)."""
    height_property: str = "height"
    """Feature property holding the roof's height above ground (m; OSM ``height``). A
    number, or a string with a unit: ``"12"``, ``"12 m"``, ``"40 ft"``, ``"12'6\""``."""
    min_height_property: str | None = "min_height"
    """Feature property holding the base's height above ground (m; OSM ``min_height``);
    missing: from the levels, else ground (0 m)."""
    levels_property: str | None = "building:levels"
    """Feature property giving the roof in storeys (OSM ``building:levels``) where the
    height is missing: roof = levels x ``level_height_m``."""
    min_level_property: str | None = "building:min_level"
    """Feature property giving the base in storeys where ``min_height`` is missing."""
    level_height_m: float = Field(3.0, gt=0.0, le=100.0)
    """Height (m) of one storey."""
    default_height_m: float | None = Field(None, gt=0.0)
    """Roof height (m) of a feature with neither height nor levels; omitted: an error."""
    name_property: str | None = "name"
    """Feature property naming the PV. A blank or repeated name is made unique with the
    feature's id (``id_property``, else the feature's ``id``, else its index)."""
    id_property: str | None = "osm_id"
    """Feature property holding the feature's id (OSM's ``osm_id``; ``@id`` is tried too)."""
    coordinates: Literal["local", "lonlat", "crs"] = "local"
    """``local``: x, y in metres; ``lonlat``: WGS84 degrees, projected with the azimuthal
    equidistant projection at ``origin_lonlat`` (pyproj; x east, y north, distances from
    the origin true); ``crs``: in the coordinate reference system ``crs``, taken by pyproj
    to the same projection."""
    crs: str | None = None
    """The coordinates' CRS for ``coordinates: crs`` (``EPSG:32632``, a PROJ string)."""
    origin_lonlat: Vec2 | None = None
    """Tangent-plane origin (deg) for ``lonlat`` and ``crs`` coordinates."""
    nonconvex: Literal["split", "hull", "error"] = "split"
    """A non-convex or holed footprint: split into convex pieces that cover it exactly
    (named ``<name>/1``, ``<name>/2``, ...), replaced by its convex hull (with a warning),
    or an error."""
    invalid: Literal["repair", "error"] = "repair"
    """A self-intersecting footprint: repaired (shapely's ``make_valid``, with a warning)
    or an error. A footprint of zero area is always an error."""
    skip: list[Literal["Point", "MultiPoint", "LineString", "MultiLineString"]] = Field(
        default_factory=list)
    """Geometry types to leave out (an overpass-turbo export holds entrances and shops as
    ``Point``, fences as ``LineString``): skipped with one warning that counts them;
    any other feature that is not a polygon is an error (a ``GeometryCollection`` too:
    it may hold a building)."""

    @field_validator("origin_lonlat")
    @classmethod
    def _origin_on_earth(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        lon, lat = v
        if abs(lon) > 360.0 or abs(lat) > 360.0:
            raise ValueError(f"[{lon:g}, {lat:g}] is no longitude/latitude: origin_lonlat is "
                             "[longitude, latitude] in degrees, not projected metres")
        if not -90.0 <= lat <= 90.0:
            raise ValueError(f"latitude {lat:g} is beyond +-90 deg: origin_lonlat is "
                             "[longitude, latitude]")
        if abs(lat) == 90.0:
            raise ValueError("a pole has no east: a projection there has no x axis; "
                             "put origin_lonlat off it, near the buildings")
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"longitude {lon:g} is beyond +-180 deg: write it within "
                             f"[-180, 180] ({(lon + 180.0) % 360.0 - 180.0:g})")
        return v

    @model_validator(mode="after")
    def _origin(self) -> FootprintImport:
        if self.coordinates in ("lonlat", "crs") and self.origin_lonlat is None:
            raise ValueError(f"origin_lonlat is required for {self.coordinates} coordinates")
        if self.coordinates == "crs" and not self.crs:
            raise ValueError("crs is required for coordinates: crs")
        return self


class CapsuleSpec(_PVBase):
    """Every point within ``radius_m`` of the segment from ``start_m`` to ``end_m``.

    A pipe, a mast's guy wire, a corridor along a flight path.
    """

    kind: Literal["capsule"]
    """Shape kind."""
    start_m: Vec3
    """One end of the axis (m)."""
    end_m: Vec3
    """The other end of the axis (m)."""
    radius_m: Length
    """Radius about the axis (m)."""

    def shape(self) -> Capsule:
        """The shape object."""
        return Capsule(np.array(self.start_m), np.array(self.end_m), self.radius_m)


PVSpec = Annotated[
    HemisphereSpec | BallSpec | EllipsoidSpec | BoxSpec | PolytopeSpec | CylinderSpec | PrismSpec
    | CapsuleSpec,
    Field(discriminator="kind"),
]

