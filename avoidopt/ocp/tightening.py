"""One tightening everywhere: the clearance every exclusion row keeps, from the envelope in force.

The nodes, the chords between them and the terminal ray all keep the same clearance (m)

    clearance = margin + sagitta + defect    (between nodes; margin alone otherwise)

from every PV (ARCHITECTURE.md section 2). ``margin`` is the clearance asked for (half the
wing span by default); ``sagitta`` bounds how far the flown path over one interval strays
from the chord of its end nodes; ``defect`` bounds how far the integrator's end node lies
from the end of the true path over one interval. Both are computed from the envelope of the
solve (widened bounds included), so an overspeed start gets the larger figures it needs.
The terminal ray keeps the same clearance, so the shifted solution extended along the ray
satisfies the node and chord rows of the next problem (recursive feasibility).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from avoidopt.aircraft import atmosphere as isa
from avoidopt.aircraft.backend import numpy_backend
from avoidopt.aircraft.data import AircraftData
from avoidopt.aircraft.dynamics import f, lift_drag_n, max_thrust_n, step
from avoidopt.ocp.envelope import Envelope

DEFECT_SAFETY = 1.5
"""Factor on the largest sampled integrator defect (the certificate checks the real one)."""
DEFECT_SAMPLES = 3000
"""Random states and inputs at which the integrator defect is sampled (plus the corners)."""
REFERENCE_STEPS = 8
"""RK4 steps of the reference integration of one interval. On the trap's envelope the
sampled bound is 0.0810188200 m with 32 steps and 0.0810188126 m with 8 (7e-9 m apart), in
19 ms instead of 72: a new envelope (a bound widened by a plan's input at its limit) is
sampled inside the cycle whose solve it is."""
BOX_GRID = (("z", 100.0), ("gamma", 0.01), ("V", 5.0), ("alpha", 0.005), ("mu", 0.01),
            ("throttle", 0.01))
"""Grid (m, rad, m/s, rad, rad, 1) widened bounds of the sampled box go out to."""
SPEED_SLACK_MPS = 5.0
"""Airspeed beyond the node bound allowed for between nodes (the bound holds at nodes only)."""


@dataclass(frozen=True)
class Tightening:
    """The clearance (m) of one solve and what it is made of.

    Attributes:
        margin_m: Clearance asked for (safety.margin_m).
        sagitta_m: Bound on the distance between the path over an interval and its chord.
        defect_m: Bound on the integrator's defect over one interval (position, m).
        between_nodes: Whether the chords are constrained (sagitta and defect count).
    """

    margin_m: float
    sagitta_m: float
    defect_m: float
    between_nodes: bool

    @property
    def clearance_m(self) -> float:
        """Distance (m) every node, chord and the terminal ray keep from every PV."""
        if not self.between_nodes:
            return self.margin_m
        return self.margin_m + self.sagitta_m + self.defect_m

    def to_record(self) -> dict[str, float | bool]:
        """JSON form for ``result.json``'s ``safety`` section."""
        return {"margin_m": self.margin_m, "sagitta_m": self.sagitta_m,
                "defect_m": self.defect_m, "between_nodes": self.between_nodes,
                "clearance_m": self.clearance_m}


def _finite(a: np.ndarray, fallback: float, lowest: bool = False) -> float:
    """Largest (or smallest) finite entry of ``a``; ``fallback`` when there is none."""
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if not a.size:
        return fallback
    return float(a.min() if lowest else a.max())


def sagitta_bound_m(ac: AircraftData, dt_s: float, V_max_mps: float, alpha_min_rad: float,
                    alpha_max_rad: float) -> float:
    """Largest distance (m) between the path over one interval and the chord of its ends.

    Relative to a PV of constant velocity the path q(t) has the aircraft's acceleration,
    and ``|q(t) - chord(t)| <= a_max dt^2 / 8`` for ``|q''| <= a_max``. Here
    ``a_max = (T_max + |L| + |D|) / m + g`` over sea-level density (the densest air
    allowed), speeds up to ``V_max_mps`` + 5 m/s and the angle-of-attack range.
    """
    V = np.linspace(1.0, V_max_mps + SPEED_SLACK_MPS, 64)[:, None]
    alpha = np.linspace(alpha_min_rad, alpha_max_rad, 33)[None, :]
    L, D = lift_drag_n(ac, 0.0, V, alpha)
    T = max_thrust_n(ac, 0.0, V, numpy_backend())
    a_max = float(np.max((np.abs(T) + np.abs(L) + np.abs(D)) / ac.mass_kg)) + isa.G0_MPS2
    return a_max * dt_s**2 / 8.0


@lru_cache(maxsize=64)
def _defect(ac: AircraftData, dt_s: float, method: str, box: tuple[tuple[float, float], ...]
            ) -> float:
    bk = numpy_backend()
    rng = np.random.default_rng(20261215)
    lo = np.array([b[0] for b in box])
    hi = np.array([b[1] for b in box])
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * len(box), indexing="ij")).reshape(len(box), -1)
    unit = np.hstack([corners, rng.random((len(box), DEFECT_SAMPLES))])
    s = lo[:, None] + unit * (hi - lo)[:, None]  # z, gamma, V, alpha, mu, throttle
    zeros = np.zeros(s.shape[1])
    x = [zeros, zeros, s[0], s[1], zeros, s[2]]
    u = [s[3], s[4], s[5]]

    def rhs(xx, uu):
        return f(ac, xx, uu, bk)

    coarse = step(rhs, x, u, dt_s, method)
    fine = x
    for _ in range(REFERENCE_STEPS):
        fine = step(rhs, fine, u, dt_s / REFERENCE_STEPS, "rk4")
    err = np.sqrt(sum((np.asarray(coarse[i]) - np.asarray(fine[i])) ** 2 for i in range(3)))
    return DEFECT_SAFETY * float(np.max(err))


def defect_bound_m(ac: AircraftData, dt_s: float, method: str, env: Envelope) -> float:
    """Bound (m) on the position defect of one integrator step over the envelope.

    The integrator's end point after one interval is compared with a ``REFERENCE_STEPS``-step RK4
    integration of the same interval, at the corners of the envelope's box of altitude,
    flight-path angle, airspeed and inputs and at ``DEFECT_SAMPLES`` random points in it;
    the largest distance times ``DEFECT_SAFETY``. (The heading does not change the
    distance.) The certificate checks every interval's real defect against this figure.
    """
    z_lo = max(_finite(env.x_lb[:, 2], 0.0, lowest=True), 0.0)
    z_hi = min(_finite(env.x_ub[:, 2], 13000.0), 13000.0)  # the troposphere model's range
    box = ((z_lo, max(z_hi, z_lo)),
           (_finite(env.x_lb[:, 3], -np.radians(30.0), lowest=True),
            _finite(env.x_ub[:, 3], np.radians(30.0))),
           (_finite(env.x_lb[:, 5], 50.0, lowest=True), env.speed_max_mps + SPEED_SLACK_MPS),
           (float(env.u_lb[:, 0].min()), float(env.u_ub[:, 0].max())),
           (float(env.u_lb[:, 1].min()), float(env.u_ub[:, 1].max())),
           (float(env.u_lb[:, 2].min()), float(env.u_ub[:, 2].max())))
    # widened bounds go out to a grid: a larger box keeps the bound valid, and the receding
    # horizon's slowly shrinking envelopes then share the cached figure (nominal bounds
    # stay as they are)
    box = tuple((float(np.floor(lo / q) * q), float(np.ceil(hi / q) * q))
                if name in env.widened else (lo, hi)
                for (lo, hi), (name, q) in zip(box, BOX_GRID, strict=True))
    return _defect(ac, float(dt_s), method, box)


def tightening(ac: AircraftData, dt_s: float, method: str, env: Envelope, margin_m: float,
               between_nodes: bool) -> Tightening:
    """The tightening of a solve whose bounds are ``env``."""
    sagitta = sagitta_bound_m(ac, dt_s, env.speed_max_mps, float(env.u_lb[:, 0].min()),
                              float(env.u_ub[:, 0].max()))
    defect = defect_bound_m(ac, dt_s, method, env) if between_nodes else 0.0
    return Tightening(float(margin_m), sagitta, defect, bool(between_nodes))
