"""A scenario's problem sections: state, input, horizon, bounds, rates, cost, solver, safety.

And the culling of PVs out of reach.
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from avoidopt.scenario.fields import (
    MAX_ALTITUDE_M,
    MAX_LENGTH_M,
    MAX_SPEED_MPS,
    Coord,
    Frozen,
    Length,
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
    active_above: int = Field(20, ge=0, le=1_000_000)
    """With more PVs in reach than this, only those near the corridor enter the model
    (an active set, :mod:`avoidopt.ocp.active`); with as many or fewer, all of them."""
    corridor_m: float = Field(0.0, ge=0.0, le=MAX_LENGTH_M)
    """Width (m) of the corridor about the reference and the last plan, beyond the
    clearance: PVs within it enter the model first; the plan is checked against every
    other PV and each one it comes within the clearance of joins the model for another
    round. 0 (the default) puts in only the PVs the reference or the last plan comes near:
    in a district flown over, none (measured on the Buea campus at 60 m over 15 m roofs:
    0 PVs and 8 iterations against 147 PVs and 28 iterations at 50 m, 790 and 36 at
    300 m)."""
    rows_by_reach: bool = False
    """With the active set in force, give a PV node and chord rows only from the first
    node that can come near it within the clearance (:mod:`avoidopt.ocp.reach`; the
    terminal ray's always). Smaller models, but in an episode a PV closing in past its
    slot's rows rebuilds the model when no slot with earlier rows is free (a 1,000-building
    city at 100 m: 3 rebuilds in 7 cycles, against none): off unless a scenario asks."""
    rows_near_m: float | None = Field(None, ge=0.0, le=MAX_LENGTH_M)
    """Give a PV node and chord rows only at the nodes where the path a solve starts from,
    or the reference, comes within the clearance plus this (m) of it, and two nodes either
    side (:mod:`avoidopt.ocp.near`); every other pair is checked against the plan after
    the solve, and one it may come near gets rows for another round. The same compiled
    NLP serves every pattern. None (the default): every pair has rows."""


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

