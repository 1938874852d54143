"""One solve of the avoidance problem: its outcome on two axes, its numbers and its context.

A :class:`Solution` carries everything a record needs (:func:`avoidopt.records.build_record`)
in a plain :class:`SolveContext`, with no reference back to the problem that solved it.
The outcome has two axes: :class:`~avoidopt.nlp.status.Termination` (why Ipopt stopped)
and :class:`Safety` (whether the plan keeps out of every PV in the model).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avoidopt.aircraft.data import AircraftData
from avoidopt.nlp import CompiledNLP, IpoptResult, Termination
from avoidopt.ocp.culling import Culling
from avoidopt.ocp.data import OCPData
from avoidopt.ocp.envelope import Envelope
from avoidopt.ocp.tightening import Tightening
from avoidopt.scenario import Scenario
from avoidopt.shapes import CanonicalPV

SLACK_TOL = 1e-6
"""Largest exclusion slack (gauge units) a soft solution may have and still count as safe."""


@dataclass(frozen=True)
class Safety:
    """Whether the plan keeps out of every PV in the model, and if not, by how much.

    Attributes:
        safe: The plan satisfies every exclusion row (a converged hard solve, or a soft
            one whose slacks are all within :data:`SLACK_TOL`). The independent
            certificate (:mod:`avoidopt.verify`) checks the claim.
        reason: Why no safe plan was found (empty when safe).
        slack: Largest exclusion slack per PV (gauge units), when the soft problem was solved.
        penetration_m: Per PV, a lower bound (m) on how deep the plan's nodes go into it.
    """

    safe: bool
    reason: str = ""
    slack: dict[str, float] | None = None
    penetration_m: dict[str, float] = field(default_factory=dict)

    @property
    def largest_slack(self) -> float:
        """Largest exclusion slack over the PVs (gauge units); 0 without slacks (hard)."""
        return largest_slack(self.slack)

    @property
    def verdict(self) -> str:
        """``safe`` or ``no_safe_plan``."""
        return "safe" if self.safe else "no_safe_plan"

    def to_record(self) -> dict[str, Any]:
        """JSON form."""
        return {"verdict": self.verdict, "reason": self.reason, "slack": self.slack,
                "penetration_m": self.penetration_m}


def largest_slack(slack: dict[str, float] | None) -> float:
    """Largest of the per-PV exclusion slacks (gauge units); 0 when there are none."""
    return max(slack.values(), default=0.0) if slack else 0.0


def assess(termination: Termination, pvs: tuple[CanonicalPV, ...], x: np.ndarray,
           t_s: np.ndarray, slack: dict[str, float] | None = None, reason: str = "") -> Safety:
    """The safety of a plan with nodes ``x`` at times ``t_s`` against the model's ``pvs``.

    The gauge is L-Lipschitz: a node at gauge g < 1 is at least (1 - g) / L inside.
    """
    penetration = {}
    for pv in pvs:
        g = float(np.min(pv.gauge(x[:, :3], t_s)))
        if g < 1.0:
            penetration[pv.name] = (1.0 - g) / pv.lipschitz
    worst = largest_slack(slack)
    if not termination.converged:
        return Safety(False, reason or f"the solve ended {termination}", slack, penetration)
    if worst > SLACK_TOL:
        return Safety(False, reason or f"largest exclusion slack {worst:.3g}", slack,
                      penetration)
    return Safety(True, "", slack, penetration)


@dataclass(frozen=True)
class SolveContext:
    """What a solve used, as plain data: enough to write its record.

    Attributes:
        scenario_name, scenario_source, scenario_hash: The scenario it came from.
        aircraft: The aircraft data.
        N, dt_s, integrator: The horizon and its transcription.
        sizes: ``variables``, ``constraints``, ``parameters``, ``jacobian_nonzeros``,
            ``hessian_nonzeros`` of the compiled NLP.
        envelope: The bounds the solve had, per node (widened where x(t0) was outside).
        u_rate_per_s: Largest |du/dt| (3,): rad/s, rad/s, 1/s.
        gamma_rate_rps: Largest |d gamma/dt| (rad/s).
        pvs: The PVs in the model, where they were at t0.
        scene_order: Names of every PV of the scene, in the scenario's order.
        soft_penalty: The soft problem's penalty (None: the hard problem).
    """

    scenario_name: str
    scenario_source: str
    scenario_hash: str
    aircraft: AircraftData
    N: int
    dt_s: float
    integrator: str
    sizes: dict[str, int]
    envelope: Envelope
    u_rate_per_s: np.ndarray
    gamma_rate_rps: float
    pvs: tuple[CanonicalPV, ...]
    scene_order: tuple[str, ...]
    soft_penalty: float | None = None

    @classmethod
    def of(cls, scenario: Scenario, data: OCPData, nlp: CompiledNLP, env: Envelope,
           scene: OCPData, hash_: str) -> SolveContext:
        """The context of a solve of ``nlp`` (built from ``data``) in ``scene``.

        ``hash_`` is the scenario's hash, computed once by the caller (it costs 0.15 s
        for a 10,000-PV scene, too much for every cycle).
        """
        return cls(
            scenario_name=scenario.label, scenario_source=scenario.source,
            scenario_hash=hash_, aircraft=data.aircraft, N=data.N,
            dt_s=data.dt_s, integrator=data.integrator,
            sizes={"variables": nlp.n, "constraints": nlp.m, "parameters": len(nlp.params),
                   "jacobian_nonzeros": len(nlp.jac_rows),
                   "hessian_nonzeros": len(nlp.hess_rows)},
            envelope=env, u_rate_per_s=data.u_rate, gamma_rate_rps=data.gamma_rate_rps,
            pvs=data.pvs, scene_order=tuple(pv.name for pv in scene.pvs),
            soft_penalty=data.soft_penalty)


@dataclass
class Solution:
    """One solve of the avoidance problem, in SI units.

    Attributes:
        termination: Why Ipopt stopped.
        safety: Whether the plan is safe, and if not, by how much.
        message: Ipopt's message (with the soft fallback's reason).
        iterations: Ipopt iterations.
        objective: Cost (11) at the solution.
        t_s: Node times (N + 1,), s from t0.
        x: States (N + 1, 6): xc, yc, zc (m), gamma, chi (rad), V (m/s).
        u: Inputs (N, 3): alpha (rad), mu (rad), throttle.
        u_f: Terminal input (3,).
        x_ref: Reference trajectory (N + 1, 6).
        y: Node duals per PV name, (N + 1, 3) in 1/m (absent for PVs in primal form).
        eta: Terminal-ray dual per PV name, (3,) in 1/m.
        init: Label of the initial guess used (``reference``, ``shift:3``, ...).
        timings: Seconds: ``build_s``, ``compile_s``, ``solve_s``, ``callback_s``.
        ipopt: The raw driver result.
        context: What the solve used (bounds, sizes, PVs, aircraft).
    """

    termination: Termination
    safety: Safety
    message: str
    iterations: int
    objective: float
    t_s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_f: np.ndarray
    x_ref: np.ndarray
    y: dict[str, np.ndarray]
    eta: dict[str, np.ndarray]
    init: str
    timings: dict[str, float]
    ipopt: IpoptResult = field(repr=False)
    context: SolveContext = field(repr=False)
    tightening: Tightening
    """The clearance every node, chord and the terminal ray kept (m), and its parts."""
    culling: Culling | None = None
    """Which PVs were in the model and which were left out."""
    nlp_key: str = ""
    """Structure key of the compiled NLP it solved: a warm start needs the same one."""
    slots: tuple[str | None, ...] | None = None
    """With slots (:mod:`avoidopt.ocp.slots`), the PV each slot of the model held (None:
    parked); None for a model of PVs by name."""
    t0_s: float = 0.0
    """Time of node 0 on the scene's clock (s); node times are ``t0_s + t_s``."""
    x0: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """x(t0) of the solve (SI, rad)."""
    u0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """u(t0) of the solve."""
    inside: tuple[str, ...] = ()
    """PVs that hold x(t0): no safe plan can exist."""
    backend: str = "sx"
    """How the NLP's functions were evaluated: ``sx`` (CasADi's virtual machine) or ``c``
    (the generated library); the iterates are the same either way."""
    var_names: tuple[str, ...] | None = field(default=None, repr=False)
    """With slots, the names of the NLP's variables in order: a shift from this solution
    after the model was rebuilt reads its point by name."""

    @property
    def frontend(self) -> str:
        """Which front end called Ipopt: ``cyipopt`` or ``c`` (:mod:`avoidopt.nlp.native`)."""
        return self.ipopt.frontend

    @property
    def status(self) -> str:
        """One word for both axes, kept for records.

        ``infeasible`` when a converged solve has no safe plan (the soft fallback's
        least-bad manoeuvre), else the termination.
        """
        if self.termination.converged and not self.safety.safe:
            return Termination.INFEASIBLE.value
        return self.termination.value

    @property
    def slack(self) -> dict[str, float] | None:
        """Largest exclusion slack per PV (gauge units) when the soft problem was solved."""
        return self.safety.slack

    @property
    def is_optimal(self) -> bool:
        """Whether Ipopt reported an optimal point."""
        return self.termination == Termination.OPTIMAL

    @property
    def is_feasible(self) -> bool:
        """Whether the plan can be flown: converged, and safe in the model."""
        return self.termination.converged and self.safety.safe

    def to_dataframe(self, angles: str = "rad") -> Any:
        """The plan as a pandas DataFrame, one row per node, units in the column names.

        See :func:`state_frame`; the input in each row is the one held from that node
        (the last node's is ``u_f``).
        """
        return state_frame(self.t_s, self.x, np.vstack([self.u, self.u_f]), angles)


NOISE = 1e-12
"""Values within this of zero (SI units, rad) are written as zero: the solver's 1e-17 residue
of an exact zero (x(t0) = 0, wings level), far below any tolerance of the plan."""


def denoise(a: np.ndarray) -> np.ndarray:
    """``a`` with the entries within :data:`NOISE` of zero set to zero."""
    a = np.asarray(a, float)
    return np.where(np.abs(a) < NOISE, 0.0, a)


def state_frame(t_s: np.ndarray, x: np.ndarray, u: np.ndarray, angles: str = "rad") -> Any:
    """States (n, 6) and inputs (n, 3) at times ``t_s`` (s) as a pandas DataFrame.

    Columns ``t_s``, ``xc_m``, ``yc_m``, ``zc_m``, ``gamma``, ``chi``, ``V_mps``,
    ``alpha``, ``mu``, ``throttle``; angles in ``_rad`` or, with ``angles="deg"``,
    ``_deg``. Values within :data:`NOISE` of zero are written as zero (:func:`denoise`).
    """
    import pandas as pd

    if angles not in ("rad", "deg"):
        raise ValueError(f"angles must be 'rad' or 'deg', got {angles!r}")
    x, u = np.asarray(x, float).reshape(-1, 6), np.asarray(u, float).reshape(-1, 3)
    scale = np.degrees(1.0) if angles == "deg" else 1.0
    cols = {"t_s": np.asarray(t_s, float), "xc_m": x[:, 0], "yc_m": x[:, 1],
            "zc_m": x[:, 2], f"gamma_{angles}": x[:, 3] * scale,
            f"chi_{angles}": x[:, 4] * scale, "V_mps": x[:, 5],
            f"alpha_{angles}": u[:, 0] * scale, f"mu_{angles}": u[:, 1] * scale,
            "throttle": u[:, 2]}
    return pd.DataFrame({k: denoise(v) for k, v in cols.items()})
