"""The limits a scenario sets a plan, computed by the verifier from the scenario alone.

With ``avoidopt verify --scenario`` nothing the record says about its own limits is used:
the start state and input, the bounds per node (the ground, the ceiling, flight-path and
bank angles, the airspeed range from the stall speed, VMO and MMO, the angle of attack,
the throttle, the terminal altitude and flight-path angle) and the rate limits come from
the scenario's fields and the aircraft's data, with the verifier's own atmosphere and
equations of motion (:mod:`avoidopt.verify.eom`) and its own trim of an omitted angle of
attack or throttle. The result has the keys of a record's ``limits``, so
:func:`avoidopt.verify.limits.check_limits` checks the plan against it.

Where the scenario's start lies outside one of its own bounds (an overspeed start, say),
that bound cannot be asked of the plan: it is widened to the start's value, for every node.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import fsolve

from avoidopt.verify.eom import PointMass

KT_MPS = 0.514444
"""One knot (m/s)."""
GRAVITY_MPS2 = 9.80665
"""Standard gravity (m/s^2)."""
TRIM_TOL = 1e-9
"""Largest residual (rad/s, m/s^2) of the verifier's trim."""


def trim(model: PointMass, x0: np.ndarray, mu_rad: float, alpha_rad: float | None,
         throttle: float | None) -> tuple[float, float]:
    """Angle of attack (rad) and throttle with gamma_dot = V_dot = 0 at ``x0`` (given ones kept).

    Raises:
        ValueError: When no trim is found.
    """
    def residual(z: np.ndarray) -> np.ndarray:
        a = z[0] if alpha_rad is None else alpha_rad
        t = z[1] if throttle is None else throttle
        r = model.rates(x0, np.array([a, mu_rad, t]))
        return np.array([r[3] if alpha_rad is None else 0.0, r[5] if throttle is None else 0.0])

    z, _, _, msg = fsolve(residual, np.array([0.05, 0.5]), xtol=1e-13, full_output=True)
    if not np.all(np.isfinite(z)) or np.max(np.abs(residual(z))) > TRIM_TOL:
        raise ValueError(f"the verifier finds no trim at the scenario's start ({msg})")
    return (float(z[0]) if alpha_rad is None else alpha_rad,
            float(z[1]) if throttle is None else throttle)


def scenario_limits(sc: Any) -> dict[str, Any]:
    """The ``limits`` (record form, SI, rad) the scenario ``sc`` sets a plan from its start."""
    ac = sc.aircraft_data.model_dump(mode="json")
    model = PointMass(ac)
    b, r, h = sc.bounds, sc.rates, sc.horizon
    x0 = sc.initial_state.as_array()
    ui = sc.initial_input
    mu0 = float(np.radians(ui.mu_deg))
    alpha0, thr0 = trim(model, x0, mu0, None if ui.alpha_deg is None else
                        float(np.radians(ui.alpha_deg)), ui.throttle)
    _, rho, a = model._atmosphere(np.array(x0[2]))
    _, rho_sl, _ = model._atmosphere(np.array(0.0))
    cl_max = float(ac["aerodynamics"]["cl_max"])
    stall = np.sqrt(2 * float(ac["mass_kg"]) * GRAVITY_MPS2
                    / (float(rho) * float(ac["wing_area_m2"]) * cl_max))
    lim = ac["limits"]
    v_min = b.V_min_mps if b.V_min_mps is not None else 1.2 * float(stall)
    v_max = b.V_max_mps if b.V_max_mps is not None else min(
        lim["vmo_kt"] * KT_MPS * float(np.sqrt(rho_sl / rho)), lim["mmo"] * float(a))
    z_max = lim["ceiling_m"] if b.z_max_m is None else b.z_max_m
    g = np.radians(b.gamma_max_deg)
    N = h.N
    x_lb = np.tile([-np.inf, -np.inf, b.z_min_m, -g, -np.inf, v_min], (N + 1, 1))
    x_ub = np.tile([np.inf, np.inf, z_max, g, np.inf, v_max], (N + 1, 1))
    x_lb[N, 2] = max(b.z_min_m, b.terminal_z_min_m)
    x_lb[N, 3] = max(-g, np.radians(b.terminal_gamma_min_deg))
    x_ub[N, 3] = min(g, np.radians(b.terminal_gamma_max_deg))
    alpha = np.radians([lim["alpha_min_deg"] if b.alpha_min_deg is None else b.alpha_min_deg,
                        lim["alpha_max_deg"] if b.alpha_max_deg is None else b.alpha_max_deg])
    mu = np.radians(b.mu_max_deg)
    u0 = np.array([alpha0, mu0, thr0])
    u_lb = np.tile([alpha[0], -mu, b.throttle_min], (N + 1, 1))
    u_ub = np.tile([alpha[1], mu, b.throttle_max], (N + 1, 1))
    widened = []
    for lo, hi, v, names in ((x_lb, x_ub, x0, ("xc", "yc", "zc", "gamma", "chi", "V")),
                             (u_lb, u_ub, u0, ("alpha", "mu", "throttle"))):
        for n, name in enumerate(names):
            if v[n] < lo[0, n] or v[n] > hi[0, n]:
                lo[:, n] = np.minimum(lo[:, n], v[n])
                hi[:, n] = np.maximum(hi[:, n], v[n])
                widened.append(name)

    def rows(m: np.ndarray) -> list[list[float | None]]:
        return [[float(v) if np.isfinite(v) else None for v in row] for row in m]

    return {"x0": x0.tolist(), "u0": u0.tolist(), "x_lb": rows(x_lb), "x_ub": rows(x_ub),
            "u_lb": rows(u_lb), "u_ub": rows(u_ub),
            "u_rate_per_s": [float(np.radians(r.alpha_dps)), float(np.radians(r.mu_dps)),
                             float(r.throttle_ps)],
            "gamma_rate_rps": float(np.radians(r.gamma_dps)), "widened": widened}
