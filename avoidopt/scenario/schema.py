"""The scenario schema: frozen pydantic models, unknown keys forbidden, units in field names."""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from avoidopt.aircraft.data import AircraftData, load_aircraft
from avoidopt.shapes import Box, CanonicalPV, Cylinder, NormBall, Polytope, rotation

MAX_LENGTH_M = 1e7
"""Largest coordinate or size (m) accepted anywhere: 10,000 km, beyond any scene."""
MAX_SPEED_MPS = 500.0
"""Largest airspeed or PV speed (m/s) accepted."""
MAX_ALTITUDE_M = 20000.0
"""Largest altitude (m) accepted for the aircraft."""

Coord = Annotated[float, Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)]
Vec3 = Annotated[list[Coord], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[Coord], Field(min_length=2, max_length=2)]
PositiveVec3 = Annotated[list[Annotated[float, Field(gt=0.0, le=MAX_LENGTH_M)]],
                         Field(min_length=3, max_length=3)]
Length = Annotated[float, Field(gt=0.0, le=MAX_LENGTH_M)]


INIT_NAMES = ("reference", "separating", "zero", "turn:1", "turn:-1")
"""The initial guesses a scenario's ``init`` names by a word (:mod:`avoidopt.guess`)."""


class Frozen(BaseModel):
    """Base of every schema model: frozen, no unknown keys, no NaN or infinity."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True
    )


class InitialState(Frozen):
    """Aircraft state x(t0)."""

    xc_m: Coord = 0.0
    """East-ish position x_c (m)."""
    yc_m: Coord = 0.0
    """Position y_c (m)."""
    zc_m: float = Field(ge=0.0, le=MAX_ALTITUDE_M)
    """Altitude z_c above ground (m)."""
    gamma_deg: float = Field(0.0, ge=-89.0, le=89.0)
    """Flight-path angle (deg)."""
    chi_deg: float = 0.0
    """Heading angle from the x axis towards y (deg)."""
    V_mps: float = Field(gt=0.0, le=MAX_SPEED_MPS)
    """True airspeed (m/s)."""

    def as_array(self) -> np.ndarray:
        """State vector in SI units with angles in rad."""
        return np.array([self.xc_m, self.yc_m, self.zc_m, np.radians(self.gamma_deg),
                         np.radians(self.chi_deg), self.V_mps])


class InitialInput(Frozen):
    """Pilot input u(t0), held along the reference trajectory."""

    mu_deg: float = Field(0.0, ge=-89.0, le=89.0)
    """Bank angle (deg)."""
    alpha_deg: float | None = None
    """Angle of attack (deg); omitted: trimmed so that gamma_dot = 0 at x(t0)."""
    throttle: float | None = Field(None, ge=0.0, le=1.0)
    """Throttle in [0, 1]; omitted: trimmed so that V_dot = 0 at x(t0)."""


class Horizon(Frozen):
    """Transcription: direct multiple shooting with piecewise-constant inputs."""

    N: int = Field(50, ge=2, le=2000)
    """Number of shooting intervals."""
    tf_s: float = Field(20.0, gt=0.0, le=600.0)
    """Horizon length (s)."""
    integrator: Literal["rk2", "euler", "rk4"] = "rk2"
    """Explicit integrator over each interval."""

    @property
    def dt_s(self) -> float:
        """Interval length (s)."""
        return self.tf_s / self.N


class Bounds(Frozen):
    """Input and state bounds, Eq. (2), (3), and the terminal bounds."""

    mu_max_deg: float = Field(20.0, gt=0.0, le=89.0)
    """Largest absolute bank angle (deg)."""
    gamma_max_deg: float = Field(20.0, gt=0.0, le=89.0)
    """Largest absolute flight-path angle (deg)."""
    alpha_min_deg: float | None = None
    """Smallest angle of attack (deg); default from the aircraft model."""
    alpha_max_deg: float | None = None
    """Largest angle of attack (deg); default from the aircraft model."""
    throttle_min: float = Field(0.0, ge=0.0, le=1.0)
    """Smallest throttle."""
    throttle_max: float = Field(1.0, ge=0.0, le=1.0)
    """Largest throttle."""
    z_min_m: float = Field(0.0, ge=-MAX_ALTITUDE_M, le=MAX_ALTITUDE_M)
    """Ground bound on altitude (m)."""
    z_max_m: float | None = Field(None, le=MAX_ALTITUDE_M)
    """Largest altitude (m); default the aircraft ceiling."""
    V_min_mps: float | None = Field(None, gt=0.0, le=MAX_SPEED_MPS)
    """Smallest airspeed (m/s); default 1.2 x the stall speed at z(t0)."""
    V_max_mps: float | None = Field(None, gt=0.0, le=MAX_SPEED_MPS)
    """Largest airspeed (m/s); default the smaller of VMO and MMO at z(t0)."""
    terminal_z_min_m: float = Field(50.0, ge=-MAX_ALTITUDE_M, le=MAX_ALTITUDE_M)
    """Smallest final altitude z_N (m)."""
    terminal_gamma_min_deg: float = 0.0
    """Smallest final flight-path angle (deg)."""
    terminal_gamma_max_deg: float = 5.0
    """Largest final flight-path angle (deg)."""

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        pairs = [("alpha_min_deg", "alpha_max_deg"), ("throttle_min", "throttle_max"),
                 ("V_min_mps", "V_max_mps"), ("terminal_gamma_min_deg", "terminal_gamma_max_deg"),
                 ("z_min_m", "z_max_m")]
        for lo, hi in pairs:
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None and b is not None and a > b:
                raise ValueError(f"{lo} ({a}) is greater than {hi} ({b})")
        return self


class Rates(Frozen):
    """Rate limits, Eq. (8a)-(8c): symmetric bounds on finite differences over one interval."""

    alpha_dps: float = Field(3.0, gt=0.0, le=360.0)
    """Largest |d alpha / dt| (deg/s)."""
    mu_dps: float = Field(10.0, gt=0.0, le=360.0)
    """Largest |d mu / dt| (deg/s)."""
    throttle_ps: float = Field(0.25, gt=0.0, le=100.0)
    """Largest |d throttle / dt| (1/s)."""
    gamma_dps: float = Field(3.0, gt=0.0, le=360.0)
    """Largest |d gamma / dt| (deg/s)."""


class Cost(Frozen):
    """Cost (11): weighted squared deviations from the reference trajectory."""

    Q: list[Annotated[float, Field(ge=0.0)]] = Field(default=[1.0] * 6, min_length=6, max_length=6)
    """Stage state weights (diagonal, order xc, yc, zc, gamma, chi, V)."""
    P: list[Annotated[float, Field(ge=0.0)]] = Field(default=[1.0] * 6, min_length=6, max_length=6)
    """Terminal state weights (diagonal)."""
    R: list[Annotated[float, Field(ge=0.0)]] = Field(default=[1.0] * 3, min_length=3, max_length=3)
    """Stage input weights (diagonal, order alpha, mu, throttle)."""
    position_unit_m: Length = 1000.0
    """Length unit of position deviations in the cost (m); the paper uses km."""
    speed_unit_mps: float = Field(100.0, gt=0.0)
    """Unit of airspeed deviations in the cost (m/s). The paper states km and rad only;
    100 m/s beside 1 km lets the plan trade airspeed for height as the paper's Fig. 7
    climb over the dome does (1 m/s keeps V within 0.1 m/s and skirts its shoulder; 1 km/s
    makes airspeed free and costs the urban scene 32 iterations instead of 19)."""


_EXPONENT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
"""A number in exponent form without a decimal point (``1e-6``): text to YAML 1.1."""


class Solver(Frozen):
    """How the NLP is formed and solved."""

    exclusion: Literal["dual", "primal"] = "dual"
    """Node exclusion through polar duals y (paper P') or, for single smooth atoms only,
    the primal form ||H (p - c)||^2 >= 1."""
    ipopt: dict[str, str | int | float] = Field(default_factory=dict)
    """Ipopt options overriding avoidopt's defaults. A number written ``1e-6`` (YAML 1.1
    reads it as text: no decimal point) is taken as the number."""

    @field_validator("ipopt")
    @classmethod
    def _exponent_numbers(cls, v: dict[str, str | int | float]) -> dict[str, str | int | float]:
        return {k: float(x) if isinstance(x, str) and _EXPONENT.fullmatch(x.strip()) else x
                for k, x in v.items()}
    codegen: bool | Literal["auto"] | None = None
    """Evaluate the NLP through generated C built with the machine's gcc, once per problem
    structure and kept in the cache (a few seconds; Hessians 10x faster, identical
    iterates): ``auto`` builds it in the background and switches when it is ready, ``true``
    builds it at once, ``false`` keeps CasADi's virtual machine. Unset: ``$AVOIDOPT_CODEGEN``
    (``auto``, ``on``, ``off``), else ``auto``."""
    frontend: Literal["cyipopt", "c"] | None = None
    """Who calls Ipopt: ``cyipopt`` (the default), or ``c``: Ipopt's C interface served
    directly by the generated C library, no Python inside an iteration (the same
    iterates; 18-26 % less time on the shipped scenarios); where there is no C library
    yet, cyipopt. Unset: ``$AVOIDOPT_FRONTEND`` (``cyipopt``, ``c``), else ``cyipopt``."""
    max_wall_time_s: float | None = Field(None, gt=0.0, le=1e6)
    """Real-time limit per solve (s); a solve that hits it ends with status ``time_limit``."""
    soft_fallback: bool = True
    """When no safe plan is found (or the aircraft starts inside a PV), solve again with
    slack on every exclusion and an exact L1 penalty: the least-bad manoeuvre, recorded
    with status ``infeasible`` and the penetration per PV."""
    soft_penalty: float = Field(1000.0, gt=0.0, le=1e12)
    """Penalty per unit of exclusion slack (gauge units) in the soft problem's cost."""


class CullingOptions(Frozen):
    """Which PVs enter the model (ARCHITECTURE.md: culling by reach)."""

    enabled: bool = True
    """Leave out PVs that no node can reach within the horizon; the terminal ray is
    checked against them after the solve and any PV it enters is put back."""
    margin_m: float = Field(0.0, ge=0.0, le=MAX_LENGTH_M)
    """Extra radius (m) added to the reachable ball 1.05 V_max t_f."""


class Safety(Frozen):
    """Clearance guarantees beyond the nodes."""

    between_nodes: bool = True
    """Keep the whole flown path out of every PV, not only the nodes: each interval's
    chord is separated from the PV by the node's dual hyperplane, with a margin for the
    path's deviation from its chord (``ocp.data.sagitta_bound_m``)."""
    margin_m: float | None = Field(None, ge=0.0, le=10000.0)
    """Clearance (m) kept from every PV by the nodes, the path between them and the
    terminal ray. Default: half the aircraft's wing span (``wing_span_m`` of its model
    file, 23.8 m for the 767), so that no wingtip enters a PV. ``0`` treats the aircraft
    as a point mass, as the paper does."""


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
    """``local``: x, y in metres; ``lonlat``: WGS84 degrees, projected onto the tangent
    plane at ``origin_lonlat`` (x east, y north); ``crs``: in the coordinate reference
    system ``crs`` (pyproj), taken to WGS84 and onto the same tangent plane."""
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

    @model_validator(mode="after")
    def _origin(self) -> FootprintImport:
        if self.coordinates in ("lonlat", "crs") and self.origin_lonlat is None:
            raise ValueError(f"origin_lonlat is required for {self.coordinates} coordinates")
        if self.coordinates == "crs" and not self.crs:
            raise ValueError("crs is required for coordinates: crs")
        return self


PVSpec = Annotated[
    HemisphereSpec | BallSpec | EllipsoidSpec | BoxSpec | PolytopeSpec | CylinderSpec | PrismSpec,
    Field(discriminator="kind"),
]


class ConstantPilotSpec(Frozen):
    """A pilot who holds the scenario's initial input for the whole episode."""

    kind: Literal["constant"] = "constant"


class ScheduleEntry(Frozen):
    """From ``t_s`` on, the pilot commands these inputs (omitted ones keep their value)."""

    t_s: float = Field(ge=0.0)
    """Time (s) from the start of the episode."""
    mu_deg: float | None = Field(None, ge=-89.0, le=89.0)
    """Bank angle (deg)."""
    alpha_deg: float | None = None
    """Angle of attack (deg)."""
    throttle: float | None = Field(None, ge=0.0, le=1.0)
    """Throttle in [0, 1]."""


class SchedulePilotSpec(Frozen):
    """A pilot who follows a time schedule of inputs, piecewise constant."""

    kind: Literal["schedule"]
    inputs: list[ScheduleEntry] = Field(min_length=1)
    """Entries in increasing ``t_s``."""

    @field_validator("inputs")
    @classmethod
    def _sorted(cls, v: list[ScheduleEntry]) -> list[ScheduleEntry]:
        times = [e.t_s for e in v]
        if times != sorted(times):
            raise ValueError("schedule entries must be in increasing t_s")
        return v


class PursuitPilotSpec(Frozen):
    """A hostile pilot who steers at a PV (pursuit guidance).

    Bank from the heading error, pitch from the flight-path error towards an aim point,
    within the bounds.
    """

    kind: Literal["pursuit"]
    target: str
    """Name of the PV aimed at."""
    aim_offset_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Aim point relative to the target's centre (m)."""
    bank_per_heading_error: float = Field(2.0, gt=0.0)
    """Commanded bank angle per unit heading error (rad/rad)."""
    alpha_per_path_error: float = Field(0.5, gt=0.0)
    """Angle-of-attack increment over trim per unit flight-path error (rad/rad)."""


PilotSpec = Annotated[ConstantPilotSpec | SchedulePilotSpec | PursuitPilotSpec,
                      Field(discriminator="kind")]


class Trigger(Frozen):
    """When the override takes control from the pilot."""

    mode: Literal["last_chance", "time_to_entry"] = "last_chance"
    """``last_chance``: when the probe from the state one cycle further ahead finds no plan, i.e.
    at the last cycle from which an avoidance plan is known to exist; ``time_to_entry``:
    when the reference enters a PV within ``time_to_entry_s``."""
    time_to_entry_s: float = Field(8.0, gt=0.0)
    """Threshold (s) on the time to PV entry along the reference (``time_to_entry``)."""
    probe: Literal["soft", "hard"] = "soft"
    """How ``last_chance`` asks whether a plan exists one cycle further ahead. ``soft``:
    the hard problem briefly from the plan in hand shifted, then the least-penetration
    problem from the reference and both turns, whose "no" takes tens of iterations;
    ``hard``: the cycle's own solve (``fallback``) one cycle further ahead; with
    ``fallback: hard`` it seldom proves infeasibility before the deadline and so fires on
    the deadline."""


class Tracking(Frozen):
    """How the plan is flown after the trigger, and how the true aircraft differs."""

    mode: Literal["perfect", "feedback"] = "perfect"
    """``perfect``: the plan's nodes are flown exactly (the paper's assumption);
    ``feedback``: an inner loop on the ground velocity's climb angle and course and on
    airspeed (with height, cross-track and along-track corrections) tracks the plan on
    the true aircraft."""
    wind_mps: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Constant wind (m/s) on the true aircraft, unknown to the planner."""
    thrust_factor: float = Field(1.0, gt=0.0)
    """True thrust over modelled thrust: a model mismatch unknown to the planner."""
    angle_gain: float = Field(2.0, gt=0.0)
    """Inner loop: angle of attack per climb-angle error (rad/rad)."""
    bank_gain: float = Field(5.0, gt=0.0)
    """Inner loop: bank angle per course error (rad/rad)."""
    speed_gain_per_mps: float = Field(0.1, gt=0.0)
    """Inner loop: throttle per airspeed error (1/(m/s))."""
    path_gain_per_s: float = Field(0.3, gt=0.0)
    """Outer corrections: commanded angle (rad) per position error over airspeed (1/s)."""


class Simulation(Frozen):
    """The receding-horizon episode of ``avoidopt simulate`` (paper Sections II.D, III.B)."""

    duration_s: float = Field(40.0, gt=0.0, le=3600.0)
    """Length of the simulated episode (s)."""
    cycle_s: float = Field(1.2, gt=0.0)
    """Period of the outer loop (s): one solve per cycle."""
    delay_s: float | None = Field(None, gt=0.0)
    """Trigger delay t_d (s): each solve starts from the state predicted t_d ahead, the
    time it has to finish; default the cycle. At most the cycle."""
    init: Literal["shift", "shift-duals", "reference", "zero"] = "shift"
    """Initial guess of each solve after the first: a previous solution shifted (with its
    multipliers for ``shift-duals``), the reference, or zero."""
    deadline: Literal["wall", "iterations", "none"] = "wall"
    """How a cycle's solves are held to their deadline: ``wall`` stops Ipopt at
    ``deadline_s`` of wall time (``max_wall_time``); ``iterations`` gives them
    ``deadline_iterations`` instead, for runs that reproduce on a noisy machine; ``none``
    only records lateness. A late solve's plan is never flown and a late probe is no
    last-chance signal."""
    deadline_s: float | None = Field(None, gt=0.0)
    """Time (s) a cycle's solves have, all together; default the trigger delay t_d."""
    deadline_iterations: int = Field(150, ge=1, le=100_000)
    """Ipopt iterations a cycle's solves have, all together, with ``deadline: iterations``."""
    first_guess_share: float = Field(0.25, gt=0.0, le=1.0)
    """Share of a cycle's deadline (wall time or iterations) the configured guess may use
    before the fallbacks get what is left; 1 leaves them only what it did not use. Over
    21 trap episodes the shifted starts that solved took 9-17 iterations and the zero
    starts 19-107 (most under 50, 5-7 ms each); the failing ones run to hundreds. With
    0.4 the first fallback often ran out of its share where no plan exists (its "no"
    needs 0.2-0.3 s). With 0.1 over the trap campaign (2026-12-17) the zero starts that
    solve in 0.1-0.3 s were cut: their median solve went 0.098 -> 0.200 s and
    the cycles over 0.25 s from 6.4 to 11.3 % of all."""
    fallback: Literal["soft", "hard"] = "soft"
    """What a cycle's solve tries after its configured guess fails. ``soft``: the
    least-penetration problem from the reference and both turns, which on sampled trap
    states found a plan wherever those hard starts did and otherwise converged to a
    definite "no" (with the plan of least penetration) in tens of iterations; ``hard``:
    the hard problem from each of them, which where no plan exists runs to the
    deadline."""
    second_guess: Literal["auto", "none", "process"] = "auto"
    """``process``: a second guess (``second_guess_init``) starts with the configured
    guess, in a second process (:mod:`avoidopt.control.second`), with its own share of
    the deadline; the first to find a plan stops the other. Needs ``deadline: wall`` and
    a spare core. ``none``: the fallbacks follow the configured guess in turn. ``auto``:
    ``process`` where the deadline is wall time and the machine has two cores for each
    episode flown at once on it (``avoidopt simulate`` on two cores; a campaign with
    one local worker per two cores), else ``none``. Over the 800 episodes of the
    trap-encounters campaign (2026-12-18) the solve p95 went 0.349 s (sequential, two
    workers) -> 0.100 s (one worker and its helper), cycles over 0.25 s 5.9 -> 2.1 %."""
    second_guess_init: Literal["shift", "fallback"] = "shift"
    """What the second process starts from. ``shift``: the latest feasible plan shifted
    (the ``shift`` guess) where the configured guess is another one and there is such a
    plan, with the configured guess's share of the deadline; the first fallback
    otherwise. ``fallback``: always the first fallback. On the same 320 trap episodes
    (2026-12-18, a faster day) ``shift`` gave a solve p95 of 0.114 s against 0.130 s."""
    pilot: PilotSpec = Field(default_factory=ConstantPilotSpec)
    """Who flies before the override and after it ends."""
    trigger: Trigger = Field(default_factory=Trigger)
    """When the override fires."""
    replan: bool = False
    """After the trigger, switch to each newer feasible plan (receding horizon) instead of
    flying the triggering plan to its end, as the paper does. A plan of least
    penetration, flown when no plan was found, gives way to the first feasible plan
    either way."""
    sample_s: float = Field(0.05, gt=0.0, le=1.0)
    """Spacing (s) of the recorded flown path."""
    tracking: Tracking = Field(default_factory=Tracking)
    """Inner loop and disturbances of the true aircraft."""

    @model_validator(mode="after")
    def _delay(self) -> Simulation:
        if self.delay_s is not None and self.delay_s > self.cycle_s:
            raise ValueError("delay_s must not exceed cycle_s")
        if self.second_guess == "process" and self.deadline != "wall":
            raise ValueError("second_guess: process needs deadline: wall (which of two "
                             "processes answers first is a matter of wall time)")
        return self

    @property
    def t_d_s(self) -> float:
        """The trigger delay (s)."""
        return self.cycle_s if self.delay_s is None else self.delay_s

    @property
    def deadline_time_s(self) -> float:
        """The time (s) a cycle's solves have: ``deadline_s``, default t_d."""
        return self.t_d_s if self.deadline_s is None else self.deadline_s


class Scenario(Frozen):
    """One avoidance problem: aircraft, state, horizon, limits, cost, solver and PVs."""

    name: str | None = None
    """Scenario name; default the file stem."""
    description: str = ""
    """Free text."""
    aircraft: str | dict[str, Any] = "b767-300"
    """Built-in aircraft id, path to an aircraft YAML file (relative to the scenario), or
    the aircraft data itself (a mapping, as the file would hold it)."""
    initial_state: InitialState
    """State x(t0)."""
    initial_input: InitialInput = Field(default_factory=InitialInput)
    """Input u(t0)."""
    horizon: Horizon = Field(default_factory=Horizon)
    """Transcription."""
    bounds: Bounds = Field(default_factory=Bounds)
    """Bounds."""
    rates: Rates = Field(default_factory=Rates)
    """Rate limits."""
    cost: Cost = Field(default_factory=Cost)
    """Cost weights."""
    init: str = "reference"
    """Initial guess: one of :data:`INIT_NAMES` (``separating`` is the reference with the
    duals that separate its nodes), or a path to a previous ``result.json``."""
    solver: Solver = Field(default_factory=Solver)
    """NLP form and Ipopt options."""
    culling: CullingOptions = Field(default_factory=CullingOptions)
    """Culling of unreachable PVs."""
    safety: Safety = Field(default_factory=Safety)
    """Clearance between nodes and a safety margin."""
    prohibited_volumes: list[PVSpec] = Field(default_factory=list)
    """The prohibited volumes."""
    footprints: list[FootprintImport] = Field(default_factory=list)
    """PVs imported from building footprints (GeoJSON)."""
    simulation: Simulation = Field(default_factory=Simulation)
    """Receding-horizon episode settings (``avoidopt simulate``)."""

    _pvs: tuple[CanonicalPV, ...] = PrivateAttr(default=())
    _source: str = PrivateAttr(default="<input>")
    _aircraft: AircraftData | None = PrivateAttr(default=None)
    _name: str = PrivateAttr(default="scenario")
    _warnings: tuple = PrivateAttr(default=())

    @property
    def warnings(self) -> tuple:
        """Problems that did not stop loading (for example a footprint's convex hull)."""
        return self._warnings

    @property
    def aircraft_data(self) -> AircraftData:
        """The resolved aircraft model."""
        if self._aircraft is None:
            self._aircraft = load_aircraft(self.aircraft)
        return self._aircraft

    @property
    def label(self) -> str:
        """Scenario name, or the file stem it was loaded from."""
        return self.name or self._name

    @property
    def pvs(self) -> tuple[CanonicalPV, ...]:
        """The PVs in canonical form (lowered at load)."""
        return self._pvs

    @property
    def source(self) -> str:
        """File the scenario came from."""
        return self._source

    @field_validator("init")
    @classmethod
    def _init(cls, v: str) -> str:
        if v not in INIT_NAMES and not v.endswith(".json"):
            raise ValueError(f"init must be one of {', '.join(INIT_NAMES)} or a path to a "
                             "result .json file")
        return v
