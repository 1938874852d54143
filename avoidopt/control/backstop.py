"""The recovery backstop: a small library of escape manoeuvres, flown and checked every cycle.

Auto-GCAS predicts one fixed recovery manoeuvre every cycle and engages it when the
prediction is about to touch the terrain; ACAS X chooses from a few resolutions. The
backstop does both, with no optimiser: every cycle it flies each escape of
:data:`ESCAPES` from the state the plan would start at (and from the state one cycle
later, for its own last chance) with the aircraft's own equations of motion and the
scenario's limits, and checks each, nodes, the path between them and the terminal ray
(the straight continuation of its final state, the same condition as the NLP's), against
every PV near it with the closed-form distances of :mod:`avoidopt.verify.clearance`,
through its spatial index. An escape *clears* when its least clearance is at least the
clearance asked plus :data:`BUFFER_M` and it stays within the envelope; the best is the
one that clears by the most.

An escape is a feedback law sampled at the nodes (zero-order hold, like the NLP's
inputs): bank toward ``+-mu_max`` (or stay wings level) until its roll-out time, then
wings level; climb at up to :data:`CLIMB_SHARE` of ``gamma_max`` (less as the speed
falls toward ``V_min``), then settle to the middle of the terminal flight-path range over
the last :data:`SETTLE_S`; full throttle unless near ``V_max``. Every input is clipped to
its bounds and its rate limit. The nodes are integrated with RK4 at
:data:`SUBSTEPS` steps per interval; the path checked is those steps' chords, less
:func:`sag_m` for the curve between them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avoidopt.aircraft import atmosphere as isa
from avoidopt.aircraft.backend import numpy_backend
from avoidopt.aircraft.dynamics import f, max_thrust_n
from avoidopt.aircraft.simulate import trim
from avoidopt.nlp import Termination
from avoidopt.ocp import OCPData
from avoidopt.verify.clearance import Clearance, Segments

BUFFER_M = 1.0
"""An escape clears when it keeps the clearance asked plus this (m): the true path flown
from its nodes (SciPy's RK45) differs from the RK4 steps checked by far less."""
CLIMB_SHARE = 0.8
"""Share of ``gamma_max`` an escape climbs at, at most."""
SETTLE_S = 8.0
"""Time (s) before the end over which a climb settles to the terminal flight-path range."""
ROLL_OUT_S = 3.0
"""Time (s) before the end at which a turn held to the end rolls out."""
SUBSTEPS = 1
"""RK4 steps per node interval."""
SLOW_MARGIN_MPS = 15.0
"""A slow escape bleeds its speed to ``V_min`` plus this (m/s)."""
SPEED_GUARD_MPS = 8.0
"""Below ``V_min`` plus this, the climb is given back to hold the speed."""
ALTITUDE_GUARD_M = 6.0
"""An escape levels off this far (m) inside the altitude bounds."""
ALTITUDE_GUARD_S = 6.0
"""Time constant (s) of the level-off toward an altitude bound."""
SEARCH_STEPS = 16
"""Golden-section steps on a chord that may be near: the bound is within 5e-4 of the
chord's length (2.4 cm on a 52 m chord) of the least distance, and never above it."""
REACH_M = 25.0
"""Distances are computed exactly up to the clearance plus this (m); beyond, ">= reach"."""


@dataclass(frozen=True)
class Escape:
    """One manoeuvre of the library.

    Attributes:
        name: Its name in the records.
        bank: -1 (right: heading decreasing), 0 (wings level) or +1 (left).
        climb: Whether it climbs (else it holds the flight-path angle near level).
        bank_s: How long (s) the bank is held before rolling out (inf: until
            :data:`ROLL_OUT_S` before the end).
    """

    name: str
    bank: int
    climb: bool
    bank_s: float = np.inf
    slow: bool = False
    """Bleed the speed to ``V_min`` plus :data:`SLOW_MARGIN_MPS` (a tighter turn: its
    radius goes with the speed squared); else full throttle up to near ``V_max``."""


ESCAPES: tuple[Escape, ...] = (
    Escape("climb", 0, True),
    Escape("climbing-left", 1, True),
    Escape("climbing-right", -1, True),
    Escape("climbing-left-half", 1, True, 10.0),
    Escape("climbing-right-half", -1, True, 10.0),
    Escape("slow-left", 1, False, slow=True),
    Escape("slow-right", -1, False, slow=True),
    Escape("straight", 0, False),
)
"""The escape library, in order of preference among equals."""


@dataclass
class Assessment:
    """One escape flown from one state and checked.

    Attributes:
        escape: The manoeuvre.
        clearance_m: Its least signed distance (m) to any PV: nodes, path, terminal ray
            (capped at the clearance asked plus :data:`REACH_M`).
        pv: The PV it comes closest to (None: none within the reach).
        at_s: When (s, scene clock; inf: on the terminal ray's far part).
        exact: Whether that distance is a closed form (else a lower bound).
        envelope: Whether every node is within the state bounds, the final one within the
            terminal bounds.
        clears: Whether it keeps the clearance asked plus :data:`BUFFER_M`, in the envelope.
    """

    escape: Escape
    clearance_m: float
    pv: str | None
    at_s: float
    exact: bool
    envelope: bool
    clears: bool
    nodes: np.ndarray = field(repr=False)
    inputs: np.ndarray = field(repr=False)

    def to_record(self) -> dict[str, Any]:
        """JSON form (no trajectory)."""
        return {"escape": self.escape.name, "clearance_m": float(self.clearance_m),
                "pv": self.pv, "at_s": float(self.at_s), "exact": bool(self.exact),
                "envelope": bool(self.envelope), "clears": bool(self.clears)}


@dataclass
class Library:
    """The library flown from one state: every escape, and the best."""

    t0_s: float
    escapes: list[Assessment]
    wall_s: float = 0.0
    """Wall time (s) of the call that flew and checked it (all its starts together)."""
    cpu_s: float = 0.0
    """The process's CPU time (s) in that call: well below ``wall_s``, the machine ran
    something else."""

    @property
    def clearing(self) -> list[Assessment]:
        """The escapes that clear."""
        return [a for a in self.escapes if a.clears]

    @property
    def best(self) -> Assessment:
        """The escape that clears by the most; with none, the one of least penetration."""
        pool = self.clearing or [a for a in self.escapes if a.envelope] or self.escapes
        return max(pool, key=lambda a: a.clearance_m)

    @property
    def any_clears(self) -> bool:
        """Whether some escape clears."""
        return bool(self.clearing)


class EscapeSolution:
    """An escape in the shape of a :class:`~avoidopt.solution.Solution`, for the loop's plans.

    Feasible when the escape clears; its status says which escape it is.
    """

    def __init__(self, a: Assessment, t0_s: float, dt_s: float, aircraft: Any = None,
                 rate: np.ndarray | None = None):
        self.assessment = a
        self.x = a.nodes
        self.u = a.inputs
        self.u_f = a.inputs[-1].copy()
        """The input handed back at the end: toward the trim of the final state, wings
        level (the terminal ray's steady flight), by at most one interval's rates
        (``rate``, per s); the last input where no trim exists."""
        if aircraft is not None and rate is not None:
            try:
                alpha, thr = trim(aircraft, a.nodes[-1], 0.0)
            except ValueError:
                return
            step = rate * dt_s  # within one interval's rate of the last input
            self.u_f = np.clip([alpha, 0.0, thr], self.u_f - step, self.u_f + step)
        self.t_s = np.arange(len(a.nodes)) * dt_s
        self.t0_s = t0_s
        self.iterations = 0
        self.init = "backstop"
        self.timings = {"solve_s": 0.0}
        self.slack = None
        self.message = ""
        self.termination = Termination.OPTIMAL if a.clears else Termination.INFEASIBLE

    @property
    def is_feasible(self) -> bool:
        """Whether the escape clears."""
        return self.assessment.clears

    @property
    def status(self) -> str:
        """``backstop:NAME`` (``backstop-least:NAME`` when no escape cleared)."""
        kind = "backstop" if self.assessment.clears else "backstop-least"
        return f"{kind}:{self.assessment.escape.name}"


class Backstop:
    """Flies and checks the escape library (see the module docstring).

    Args:
        data: The scene's numbers (aircraft, bounds, rates, horizon, clearance asked).
        clearance: The scene's regions, indexed (:class:`~avoidopt.verify.clearance.Clearance`).
        escapes: The library (default :data:`ESCAPES`).
    """

    def __init__(self, data: OCPData, clearance: Clearance,
                 escapes: tuple[Escape, ...] = ESCAPES):
        self.data = data
        self.clearance = clearance
        self.escapes = escapes
        self.margin_m = float(data.margin_m)
        self._bk = numpy_backend()

    # ---- flying ----

    def fly(self, x0: np.ndarray, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fly every escape from each start.

        Args:
            x0: Start states (B, 6).
            u0: Inputs held before the start (B, 3).

        Returns:
            Nodes (B, E, N + 1, 6), inputs (B, E, N, 3) and the RK4 steps
            (B, E, N * SUBSTEPS + 1, 6).
        """
        d = self.data
        B, E = len(x0), len(self.escapes)
        x = np.repeat(np.asarray(x0, float)[:, None], E, axis=1).reshape(-1, 6)
        u = np.repeat(np.asarray(u0, float)[:, None], E, axis=1).reshape(-1, 3)
        bank = np.tile([e.bank for e in self.escapes], B).astype(float)
        climb = np.tile([e.climb for e in self.escapes], B)
        bank_s = np.tile([e.bank_s for e in self.escapes], B)
        slow = np.tile([e.slow for e in self.escapes], B)
        tf = d.N * d.dt_s
        h = d.dt_s / SUBSTEPS
        nodes, inputs, steps = [x.copy()], [], [x.copy()]
        for k in range(d.N):
            u = self._law(k * d.dt_s, tf, x, u, bank, climb, bank_s, slow)
            inputs.append(u.copy())
            for _ in range(SUBSTEPS):
                x = self._rk4(x, u, h)
                steps.append(x.copy())
            nodes.append(x.copy())

        def shape(a: list[np.ndarray], w: int) -> np.ndarray:
            return np.stack(a, axis=1).reshape(B, E, len(a), w)

        return shape(nodes, 6), shape(inputs, 3), shape(steps, 6)

    def _rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.stack(f(self.data.aircraft, x.T, u.T, self._bk), axis=1)

    def _rk4(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        k1 = self._rhs(x, u)
        k2 = self._rhs(x + 0.5 * h * k1, u)
        k3 = self._rhs(x + 0.5 * h * k2, u)
        k4 = self._rhs(x + h * k3, u)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _law(self, t: float, tf: float, x: np.ndarray, u_prev: np.ndarray, bank: np.ndarray,
             climb: np.ndarray, bank_s: np.ndarray, slow: np.ndarray) -> np.ndarray:
        """The inputs (n, 3) each escape sets at node time ``t`` (s) from states ``x``."""
        d, ac = self.data, self.data.aircraft
        z, gamma, V = x[:, 2], x[:, 3], x[:, 5]
        step = d.u_rate * d.dt_s
        # bank: held toward +-mu_max until the roll-out, then wings level
        rolling_out = (t >= np.minimum(bank_s, tf - ROLL_OUT_S))
        mu_t = np.where(rolling_out, 0.0, bank * 0.95 * d.u_ub[1])
        mu = np.clip(mu_t, u_prev[:, 1] - step[1], u_prev[:, 1] + step[1])
        mu = np.clip(mu, d.u_lb[1], d.u_ub[1])
        # flight-path angle: climb, settle to the terminal range at the end, speed guard
        g_lo = max(d.xN_lb[3], d.x_lb[3])
        g_hi = min(d.xN_ub[3], d.x_ub[3])
        g_end = 0.5 * (g_lo + g_hi)
        g_climb = min(CLIMB_SHARE * d.x_ub[3], np.radians(15.0))
        g_cmd = np.where(climb, g_climb, g_end)
        g_cmd = np.where(t >= tf - SETTLE_S, g_end, g_cmd)
        guard = np.clip((V - d.x_lb[5] - SPEED_GUARD_MPS) / SPEED_GUARD_MPS, 0.0, 1.0)
        g_cmd = np.where(g_cmd > g_end, g_end + guard * (g_cmd - g_end), g_cmd)
        # the altitude bounds: a climb rate that reaches ``ALTITUDE_GUARD_M`` inside them in
        # ``ALTITUDE_GUARD_S``, never below the terminal range's floor (plus a hair)
        span = ALTITUDE_GUARD_S * V
        g_ceiling = np.arcsin(np.clip((d.x_ub[2] - ALTITUDE_GUARD_M - z) / span, -1.0, 1.0))
        g_floor = np.arcsin(np.clip((d.x_lb[2] + ALTITUDE_GUARD_M - z) / span, -1.0, 1.0))
        g_cmd = np.minimum(g_cmd, np.maximum(g_ceiling, g_lo + np.radians(0.1)))
        g_cmd = np.maximum(g_cmd, g_floor)
        g_rate = 0.8 * d.gamma_rate_rps
        g_dot = np.clip(0.5 * (g_cmd - gamma), -g_rate, g_rate)
        # angle of attack for that flight-path rate at the new bank (lift from Eq. 1d)
        v_slow = d.x_lb[5] + SLOW_MARGIN_MPS
        thr = np.where(slow & (v_slow < V), d.u_lb[2], d.u_ub[2])
        thr = np.where(slow & (np.abs(V - v_slow) <= 2.0), u_prev[:, 2], thr)
        thr = np.where(d.x_ub[5] - 5.0 < V, d.u_lb[2], thr)
        thr = np.clip(thr, u_prev[:, 2] - step[2], u_prev[:, 2] + step[2])
        T = thr * max_thrust_n(ac, z, V, self._bk)
        m, g = ac.mass_kg, isa.G0_MPS2
        lift = m * (V * g_dot + g * np.cos(gamma)) / np.maximum(np.cos(mu), 0.2)
        qs = 0.5 * isa.density_kgpm3(z) * V**2 * ac.wing_area_m2
        cl = (lift - T * np.sin(u_prev[:, 0])) / qs
        alpha = (cl - ac.aerodynamics.cl0) / ac.aerodynamics.cl_alpha_per_rad
        alpha = np.clip(alpha, u_prev[:, 0] - step[0], u_prev[:, 0] + step[0])
        alpha = np.clip(alpha, d.u_lb[0], d.u_ub[0])
        return np.column_stack([alpha, mu, np.clip(thr, d.u_lb[2], d.u_ub[2])])

    # ---- checking ----

    def assess(self, starts: list[tuple[np.ndarray, np.ndarray, float]]) -> list[Library]:
        """Fly and check the library from each ``(state, input before, t0_s)``."""
        wall, cpu = time.perf_counter(), time.process_time()
        d = self.data
        x0 = np.array([s[0] for s in starts], float)
        u0 = np.array([s[1] for s in starts], float)
        nodes, inputs, steps = self.fly(x0, u0)
        B, E, S = steps.shape[:3]
        h = d.dt_s / SUBSTEPS
        t_rel = np.arange(S) * h
        limit = self.margin_m + REACH_M
        # every escape's chords, then its terminal ray's pieces, in one query
        segs, owner = [], []
        for b in range(B):
            t = starts[b][2] + t_rel
            for e in range(E):
                p = steps[b, e, :, :3]
                segs.append(Segments.path(p, t))
                owner.append(np.full(S - 1, b * E + e))
                xN = nodes[b, e, -1]
                vN = xN[5] * np.array([np.cos(xN[3]) * np.cos(xN[4]),
                                       np.cos(xN[3]) * np.sin(xN[4]), np.sin(xN[3])])
                ray = self.clearance.ray_segments(xN[:3], vN, float(t[-1]), limit)
                segs.append(ray)
                owner.append(np.full(len(ray), b * E + e))
        seg = Segments(*(np.concatenate([getattr(s, a) for s in segs])
                         for a in ("a", "b", "t_a", "t_b")))
        own = np.concatenate(owner)
        near = self.clearance.nearest(seg, limit, SEARCH_STEPS)
        sag = np.zeros(len(seg))
        chord_sag = sag_m(steps, h).reshape(-1)  # (B * E * (S - 1),) in the order above
        is_chord = np.concatenate([np.full(len(s), i % 2 == 0) for i, s in enumerate(segs)])
        sag[is_chord] = chord_sag
        dist = np.minimum(near.distance_m - sag, limit)
        envelope = self._in_envelope(nodes, inputs)
        libs = []
        for b in range(B):
            out = []
            for e in range(E):
                sel = np.flatnonzero(own == b * E + e)
                j = sel[int(np.argmin(dist[sel]))]
                c = float(dist[j])
                hit = int(near.region[j])
                ok = bool(envelope[b, e])
                out.append(Assessment(
                    self.escapes[e], c, self.clearance.names[hit] if hit >= 0 else None,
                    float(seg.t_a[j]), bool(near.exact[j]), ok,
                    ok and c >= self.margin_m + BUFFER_M, nodes[b, e], inputs[b, e]))
            libs.append(Library(starts[b][2], out))
        spent, spent_cpu = time.perf_counter() - wall, time.process_time() - cpu
        for lib in libs:
            lib.wall_s, lib.cpu_s = spent, spent_cpu
        return libs

    def _in_envelope(self, nodes: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """(B, E): whether each escape stays within the envelope (1e-9 slack).

        Every node within the state bounds (the start excepted), the last within the
        terminal ones, every input within its bounds.
        """
        d, tol = self.data, 1e-9
        x = nodes[:, :, 1:]
        ok = np.all((x >= d.x_lb - tol) & (x <= d.x_ub + tol), axis=(2, 3))
        last = nodes[:, :, -1]
        ok &= np.all((last >= d.xN_lb - tol) & (last <= d.xN_ub + tol), axis=2)
        ok &= np.all((inputs >= d.u_lb - tol) & (inputs <= d.u_ub + tol), axis=(2, 3))
        return ok


def sag_m(steps: np.ndarray, h: float) -> np.ndarray:
    """How far (m) the path between two RK4 steps may stray from their chord: (..., S - 1).

    Linear interpolation over a step of ``h`` s is within ``a h^2 / 8`` of a path whose
    acceleration stays below ``a``; ``a`` is taken as twice the larger of the ends' (from
    the speed's rate and the turn of the velocity, by differences of the steps) plus
    1 m/s^2. At 0.2 s and a few m/s^2 that is a few centimetres.
    """
    v = np.diff(steps[..., :3], axis=-2) / h  # mean velocity over each step
    acc = np.linalg.norm(np.diff(v, axis=-2), axis=-1) / h  # between consecutive steps
    pad = np.concatenate([acc[..., :1], acc, acc[..., -1:]], axis=-1)
    a = 2.0 * np.maximum(pad[..., :-1], pad[..., 1:]) + 1.0
    return a * h * h / 8.0


def scene_clearance(problem: Any) -> Clearance:
    """The regions of a problem's scene, indexed, as the verifier reads them.

    From the scenario's own PV descriptions and footprints while the scene is the
    scenario's (no PV set or moved from Python); else from the scene's PVs' records
    (their canonical atoms, read by the verifier's own code).
    """
    from avoidopt.verify.regions import from_record, regions_of

    pvs, base = problem.scene.pvs, problem.scenario.pvs
    if len(pvs) == len(base) and all(a is b for a, b in zip(pvs, base, strict=True)):
        regions = regions_of(problem.scenario)
        if len(regions) == len(pvs):
            return Clearance(regions)
    return Clearance([from_record(pv.to_record()) for pv in pvs])


def plan_clearance(clearance: Clearance, x: np.ndarray, t_s: np.ndarray,
                   margin_m: float) -> tuple[float, str | None, float]:
    """Least signed distance (m) of a plan's nodes, chords and terminal ray to any PV.

    ``x``: node states (N + 1, 6); ``t_s``: their scene times (s). Returns the distance
    (capped at the clearance plus :data:`REACH_M`), the PV and the time (s).
    """
    limit = margin_m + REACH_M
    chords = Segments.path(x[:, :3], t_s)
    g, c, V = x[-1, 3], x[-1, 4], x[-1, 5]
    v = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    ray = clearance.ray_segments(x[-1, :3], v, float(t_s[-1]), limit)
    seg = Segments(*(np.concatenate([getattr(chords, a), getattr(ray, a)])
                     for a in ("a", "b", "t_a", "t_b")))
    near = clearance.nearest(seg, limit)
    j = int(np.argmin(near.distance_m))
    if not np.isfinite(near.distance_m[j]):
        return limit, None, float(t_s[0])
    return (float(near.distance_m[j]), clearance.names[int(near.region[j])],
            float(seg.t_a[j]))


def best_escape(problem: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """A problem's best escape from its x(t0), u(t0): nodes, inputs, terminal input, name.

    Flown and checked by a :class:`Backstop` of the problem's scene (its regions indexed
    once, again after the scene changes; the loop's own when it has one), once per state:
    the guess asks for it again in every round of a solve.
    """
    backstop = held_backstop(problem)
    at = (problem.x0.tobytes(), problem.u0.tobytes(), problem.t0_s)
    cached = getattr(problem, "_escape_at", None)
    if cached is not None and cached[0] == at and cached[1] is backstop:
        return cached[2]
    best = backstop.assess([(problem.x0, problem.u0, problem.t0_s)])[0].best
    d = problem.scene
    u_f = EscapeSolution(best, problem.t0_s, d.dt_s, d.aircraft, np.asarray(d.u_rate)).u_f
    out = (best.nodes, best.inputs, u_f, best.escape.name)
    problem._escape_at = (at, backstop, out)
    return out


def held_backstop(problem: Any) -> Backstop:
    """The :class:`Backstop` of a problem's scene.

    Its regions are indexed once, again after the scene changes (the loop's own when it
    has one).
    """
    held = problem._backstop
    if held is None or held[0] is not problem.scene.pvs:
        held = problem._backstop = (problem.scene.pvs,
                                    Backstop(problem.scene, scene_clearance(problem)))
    return held[1]


def apply_escape(problem: Any) -> str:
    """Start a problem's model at its best escape, with separating duals; the guess's label."""
    from avoidopt.ocp import apply_trajectory
    from avoidopt.ocp.initial import apply_separating_duals

    x, u, u_f, name = best_escape(problem)
    apply_trajectory(problem.model, x, u, u_f)
    apply_separating_duals(problem.model, problem.model_data)
    return f"escape:{name}"
