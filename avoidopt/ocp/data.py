"""Numbers of one optimal control problem, resolved from a scenario into SI arrays."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from avoidopt.aircraft import atmosphere as isa
from avoidopt.aircraft.data import AircraftData
from avoidopt.aircraft.simulate import simulate_held, trim
from avoidopt.errors import Problem, ScenarioError
from avoidopt.scenario.schema import Scenario
from avoidopt.shapes import CanonicalPV, polar_blocks

KT_MPS = 0.514444
"""One knot in m/s."""


@dataclass(frozen=True)
class OCPData:
    """Everything the transcription needs, in SI units (m, m/s, rad, s).

    Attributes:
        aircraft: Aircraft model.
        N: Number of intervals.
        dt_s: Interval length (s).
        integrator: ``euler``, ``rk2`` or ``rk4``.
        x0: Initial state (6,).
        u0: Initial input (3,): alpha (rad), mu (rad), throttle.
        x_lb, x_ub: State bounds (6,) for every node.
        u_lb, u_ub: Input bounds (3,).
        xN_lb, xN_ub: Terminal state bounds (6,).
        u_rate: Largest |du/dt| (3,): rad/s, rad/s, 1/s.
        gamma_rate_rps: Largest |d gamma/dt| (rad/s).
        Q, P, R: Diagonal cost weights in cost units.
        x_unit: Cost unit of each state (6,) (m or rad or m/s).
        pvs: Prohibited volumes.
        exclusion: ``dual`` or ``primal``.
        margin_m: Clearance (m) asked for from every PV (nodes, between nodes, terminal
            ray): ``safety.margin_m``, by default half the wing span. Each solve adds the
            sagitta and integrator-defect bounds of its envelope
            (:mod:`avoidopt.ocp.tightening`).
        between_nodes: Whether the path between nodes is kept out too.
    """

    aircraft: AircraftData
    N: int
    dt_s: float
    integrator: str
    x0: np.ndarray
    u0: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    xN_lb: np.ndarray
    xN_ub: np.ndarray
    u_rate: np.ndarray
    gamma_rate_rps: float
    Q: np.ndarray
    P: np.ndarray
    R: np.ndarray
    x_unit: np.ndarray
    pvs: tuple[CanonicalPV, ...]
    exclusion: str
    margin_m: float = 0.0
    between_nodes: bool = False
    soft_penalty: float | None = None
    """Exclusions with slack and this L1 penalty (the soft problem); None: hard."""
    rows_from: tuple[int, ...] = ()
    """Per PV (in the order of ``pvs``), the first node with node and chord rows (and
    duals): the nodes before it cannot come near that PV (:func:`~avoidopt.ocp.reach.first_rows`).
    Empty: every node has rows for every PV."""

    def first_row(self, k: int) -> int:
        """The first node with rows for the ``k``-th PV (0 without :attr:`rows_from`)."""
        return int(self.rows_from[k]) if self.rows_from else 0

    VALUE_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"x0", "u0", "x_lb", "x_ub", "u_lb", "u_ub", "xN_lb", "xN_ub", "margin_m"})
    """Fields that reach the NLP as parameters or variable bounds only."""

    def structure(self) -> dict[str, Any]:
        """What the transcription turns into expressions (plain JSON data): the NLP's shape.

        Every field but :attr:`VALUE_FIELDS`; of the PVs, their names, atom types and rows
        and where their polar maps ``G`` are exactly zero (the model leaves those terms
        out; centres, velocities and the shape matrices' values are parameters).
        """
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name in self.VALUE_FIELDS:
                continue
            value = getattr(self, f.name)
            if f.name == "pvs":
                value = [{"name": pv.name, **pv_structure(pv)} for pv in value]
            elif f.name == "aircraft":
                value = value.model_dump(mode="json")
            elif isinstance(value, np.ndarray):
                value = value.tolist()
            out[f.name] = value
        return out

    @property
    def t_s(self) -> np.ndarray:
        """Node times (N + 1,), s from t0."""
        return np.arange(self.N + 1) * self.dt_s

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference trajectory: the discrete model from x0 with u0 held; ((N+1, 6), (N, 3))."""
        u = np.tile(self.u0, (self.N, 1))
        return simulate_held(self.aircraft, self.x0, u, self.dt_s, self.integrator), u


def pv_structure(pv: CanonicalPV) -> dict[str, Any]:
    """What of a PV shapes the NLP (plain JSON data).

    Its atoms' structures (:attr:`~avoidopt.shapes.atoms.Atom.structure`: norms, rows and
    the params their rows bake in), where its polar map ``G`` is exactly zero, and
    whether it keeps the gauge form (round).
    """
    return {"atoms": [a.structure for a in pv.atoms],
            "polar_zeros": _zeros(polar_blocks(pv)[1]), "round": pv.gauge_is_distance}


def _zeros(G: np.ndarray) -> list[str]:
    """Rows of ``G`` as strings, ``0`` where an entry is exactly zero, ``1`` elsewhere."""
    return ["".join("0" if g == 0.0 else "1" for g in row) for row in G]


def stall_speed_mps(ac: AircraftData, z_m: float) -> float:
    """1-g stall true airspeed (m/s) at altitude ``z_m`` (m), clean configuration."""
    rho = float(isa.density_kgpm3(z_m))
    return float(np.sqrt(2 * ac.mass_kg * isa.G0_MPS2 / (rho * ac.wing_area_m2
                                                         * ac.aerodynamics.cl_max)))


def clearance_margin_m(scenario: Scenario) -> float:
    """The clearance (m) a scenario asks for: ``safety.margin_m``, default half the span."""
    if scenario.safety.margin_m is not None:
        return float(scenario.safety.margin_m)
    return 0.5 * float(scenario.aircraft_data.wing_span_m)


def resolve(scenario: Scenario) -> OCPData:
    """Turn a validated scenario into SI numbers, trimming u(t0) where it was omitted.

    Raises:
        ScenarioError: When the initial input cannot be trimmed.
    """
    ac = scenario.aircraft_data
    b, r, c, h = scenario.bounds, scenario.rates, scenario.cost, scenario.horizon
    x0 = scenario.initial_state.as_array()
    ui = scenario.initial_input
    mu0 = np.radians(ui.mu_deg)
    alpha0 = None if ui.alpha_deg is None else np.radians(ui.alpha_deg)
    throttle0 = ui.throttle
    if alpha0 is None or throttle0 is None:
        try:
            a_trim, t_trim = trim(ac, x0, mu0)
        except ValueError as exc:
            raise ScenarioError([Problem(scenario.source, "initial_input", str(exc))]) from None
        lo, hi = ac.limits.alpha_min_deg, ac.limits.alpha_max_deg
        if ui.alpha_deg is None and not lo <= np.degrees(a_trim) <= hi:
            raise ScenarioError([Problem(
                scenario.source, "initial_input",
                f"no trim within the alpha limits: trimmed alpha {np.degrees(a_trim):.1f} deg is "
                f"outside [{lo:g}, {hi:g}] deg; give alpha_deg and throttle explicitly")])
        alpha0 = a_trim if alpha0 is None else alpha0
        throttle0 = t_trim if throttle0 is None else throttle0
    u0 = np.array([alpha0, mu0, throttle0])

    z0 = x0[2]
    a0 = float(isa.speed_of_sound_mps(z0, np.sqrt))
    v_min = b.V_min_mps if b.V_min_mps is not None else 1.2 * stall_speed_mps(ac, z0)
    v_max = b.V_max_mps if b.V_max_mps is not None else min(
        ac.limits.vmo_kt * KT_MPS * float(np.sqrt(isa.RHO0_KGPM3 / isa.density_kgpm3(z0))),
        ac.limits.mmo * a0)
    alpha_lo = np.radians(ac.limits.alpha_min_deg if b.alpha_min_deg is None else b.alpha_min_deg)
    alpha_hi = np.radians(ac.limits.alpha_max_deg if b.alpha_max_deg is None else b.alpha_max_deg)
    z_max = ac.limits.ceiling_m if b.z_max_m is None else b.z_max_m
    g_max = np.radians(b.gamma_max_deg)
    x_lb = np.array([-np.inf, -np.inf, b.z_min_m, -g_max, -np.inf, v_min])
    x_ub = np.array([np.inf, np.inf, z_max, g_max, np.inf, v_max])
    xN_lb = x_lb.copy()
    xN_ub = x_ub.copy()
    xN_lb[2] = max(x_lb[2], b.terminal_z_min_m)
    xN_lb[3] = max(x_lb[3], np.radians(b.terminal_gamma_min_deg))
    xN_ub[3] = min(x_ub[3], np.radians(b.terminal_gamma_max_deg))
    mu_max = np.radians(b.mu_max_deg)
    return OCPData(
        aircraft=ac,
        N=h.N,
        dt_s=h.dt_s,
        integrator=h.integrator,
        x0=x0,
        u0=u0,
        x_lb=x_lb,
        x_ub=x_ub,
        u_lb=np.array([alpha_lo, -mu_max, b.throttle_min]),
        u_ub=np.array([alpha_hi, mu_max, b.throttle_max]),
        xN_lb=xN_lb,
        xN_ub=xN_ub,
        u_rate=np.array([np.radians(r.alpha_dps), np.radians(r.mu_dps), r.throttle_ps]),
        gamma_rate_rps=float(np.radians(r.gamma_dps)),
        Q=np.array(c.Q, dtype=float),
        P=np.array(c.P, dtype=float),
        R=np.array(c.R, dtype=float),
        x_unit=np.array([c.position_unit_m] * 3 + [1.0, 1.0, c.speed_unit_mps]),
        pvs=scenario.pvs,
        exclusion=scenario.solver.exclusion,
        margin_m=clearance_margin_m(scenario),
        between_nodes=scenario.safety.between_nodes,
    )
