"""Dynamics, bounds and rates of a record, checked from the record alone.

The discrete defects re-run the recorded integrator over each interval with the verifier's
own equations of motion (:mod:`avoidopt.verify.eom`); bounds are the recorded envelope per
node; rates are the recorded limits times the interval.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.verify.continuous import aircraft_of
from avoidopt.verify.eom import PointMass

REL_TOL = 1e-6
"""Tolerance relative to max(1, |value|) on equalities and bounds (Ipopt's tolerance)."""
STATES = ("xc", "yc", "zc", "gamma", "chi", "V")
INPUTS = ("alpha", "mu", "throttle")


def _arr(rows: list, fill: float) -> np.ndarray:
    return np.array([[fill if v is None else v for v in r] for r in rows], float)


def check_limits(record: dict[str, Any], aircraft: dict[str, Any] | None = None,
                 limits: dict[str, Any] | None = None) -> dict[str, Any]:
    """Initial state, discrete dynamics, bounds and rates of a record.

    ``limits`` (the record's own ``limits`` when omitted) are the start, bounds and rates
    to hold the plan to: with a scenario, those :func:`avoidopt.verify.envelope.
    scenario_limits` computes from it.

    Returns:
        ``{"initial_state", "dynamics", "bounds", "rates": {"max_violation", "where",
        "passed"}, "passed"}``; violations are in the quantities' SI units.
    """
    lim = record["limits"] if limits is None else limits
    tr = record["trajectory"]
    x = np.column_stack([tr[k] for k in STATES])
    u = np.column_stack([tr[k] for k in INPUTS])  # last row is u_f
    dt = float(record["horizon"]["dt_s"])
    scale_x = np.maximum(1.0, np.abs(x))
    out: dict[str, Any] = {}

    def result(name: str, viol: np.ndarray, tol: np.ndarray, labels: list[str]) -> None:
        """``viol`` > 0 is a violation (SI units); it passes within ``tol``."""
        if not viol.size:
            out[name] = {"max_violation": 0.0, "where": "", "passed": True}
            return
        k = int(np.argmax(viol - tol))
        out[name] = {"max_violation": max(float(viol.max()), 0.0), "where": labels[k],
                     "passed": bool(np.all(viol <= tol))}

    x0 = np.asarray(lim["x0"], float)
    result("initial_state", np.abs(x[0] - x0), REL_TOL * np.maximum(1.0, np.abs(x0)),
           list(STATES))

    model = PointMass(aircraft or aircraft_of(record))
    method = record["horizon"]["integrator"]
    rows = [np.abs(model.step(x[:-1], u[:-1], dt, method) - x[1:]).ravel()]
    labels = [f"interval {k} {s}" for k in range(len(x) - 1) for s in STATES]
    result("dynamics", np.concatenate(rows) if len(x) > 1 else np.zeros(0),
           REL_TOL * scale_x[1:].ravel(), labels)

    xl, xu = _arr(lim["x_lb"], -np.inf), _arr(lim["x_ub"], np.inf)
    ul, uu = _arr(lim["u_lb"], -np.inf), _arr(lim["u_ub"], np.inf)
    tol_x, tol_u = REL_TOL * scale_x, REL_TOL * np.maximum(1.0, np.abs(u))
    viol = np.concatenate([(xl - x).ravel(), (x - xu).ravel(), (ul - u).ravel(),
                           (u - uu).ravel()])
    tol = np.concatenate([tol_x.ravel(), tol_x.ravel(), tol_u.ravel(), tol_u.ravel()])
    n_x, n_u = x.size, u.size
    names = ([f"node {i} {s} low" for i in range(len(x)) for s in STATES]
             + [f"node {i} {s} high" for i in range(len(x)) for s in STATES]
             + [f"input {k} {c} low" for k in range(len(u)) for c in INPUTS]
             + [f"input {k} {c} high" for k in range(len(u)) for c in INPUTS])
    assert len(names) == 2 * n_x + 2 * n_u
    result("bounds", viol, tol, names)

    rate = np.asarray(lim["u_rate_per_s"], float) * dt
    u_all = np.vstack([np.asarray(lim["u0"], float), u])
    du = np.abs(np.diff(u_all, axis=0)) - rate
    dg = np.abs(np.diff(x[:, 3])) - float(lim["gamma_rate_rps"]) * dt
    tol = np.concatenate([(REL_TOL * np.maximum(1.0, np.abs(u))).ravel(),
                          np.full(len(dg), REL_TOL)])
    result("rates", np.concatenate([du.ravel(), dg]), tol,
           [f"input {k} {c}" for k in range(len(u)) for c in INPUTS]
           + [f"gamma, interval {k}" for k in range(len(x) - 1)])
    out["passed"] = all(v["passed"] for v in out.values())
    return out
