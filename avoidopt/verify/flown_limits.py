"""What an episode's flown samples may do: the scenario's input bounds, its rates, the ground.

Per sample of ``episode.json``'s ``flown`` path:

* every input within the scenario's input bounds (angle of attack, bank, throttle);
* between consecutive samples, no input changes by more than its rate limit allows over a
  pilot's cycle and one node interval together (the pilot's held input changes once a
  cycle, a plan's once a node; the two meet at a trigger);
* every sample at or above the ground (``min(0, z_min)``), and every sample flown by the
  override within the altitude bounds when the override started within them.

The limits are the scenario's own (:func:`~avoidopt.verify.envelope.scenario_limits`) with
``--scenario``, else the record's ``bounds`` and ``rates``. Nothing here comes from the
optimiser.
"""

from __future__ import annotations

from typing import Any

import numpy as np

REL_TOL = 1e-6
"""Tolerance relative to max(1, |value|) on bounds (Ipopt's tolerance)."""
INPUTS = ("alpha", "mu", "throttle")


def _row(v: list | None, fill: float) -> np.ndarray:
    return np.array([fill if x is None else x for x in (v or [])], float)


def record_limits(record: dict[str, Any]) -> dict[str, Any] | None:
    """The limits an episode record states (None for a record that has no ``rates``)."""
    b, r = record.get("bounds"), record.get("rates")
    if not b or not r:
        return None
    return {"x_lb": _row(b["x_lb"], -np.inf), "x_ub": _row(b["x_ub"], np.inf),
            "u_lb": _row(b["u_lb"], -np.inf), "u_ub": _row(b["u_ub"], np.inf),
            "u_rate_per_s": np.asarray(r["u_rate_per_s"], float)}


def scenario_episode_limits(sc: Any) -> dict[str, Any]:
    """The same limits from the scenario itself (its first node's bounds)."""
    from avoidopt.verify.envelope import scenario_limits

    lim = scenario_limits(sc)
    return {"x_lb": np.asarray(lim["x_lb"], float)[0], "x_ub": np.asarray(lim["x_ub"], float)[0],
            "u_lb": np.asarray(lim["u_lb"], float)[0], "u_ub": np.asarray(lim["u_ub"], float)[0],
            "u_rate_per_s": np.asarray(lim["u_rate_per_s"], float)}


def check_flown_limits(record: dict[str, Any], lim: dict[str, Any] | None,
                       cycle_s: float, dt_s: float) -> dict[str, Any]:
    """Input bounds, input rates and altitudes of the flown samples (see the module).

    Returns ``{"checked", "bounds", "rates", "altitude": {"max_violation", "where",
    "passed"}, "passed"}``; ``checked`` is False (and it passes) without limits.
    """
    if lim is None:
        return {"checked": False, "why": "the record states no rates", "passed": True}
    f = record["flown"]
    t = np.asarray(f["t"], float)
    u = np.column_stack([f[k] for k in INPUTS])
    z = np.asarray(f["zc"], float)
    mode = np.asarray(f.get("mode", ["pilot"] * len(t)))
    out: dict[str, Any] = {"checked": True}

    def result(name: str, viol: np.ndarray, labels: list[str]) -> None:
        if not viol.size:
            out[name] = {"max_violation": 0.0, "where": "", "passed": True}
            return
        k = int(np.argmax(viol))
        out[name] = {"max_violation": max(float(viol[k]), 0.0), "where": labels[k],
                     "passed": bool(viol[k] <= 0.0)}

    tol_u = REL_TOL * np.maximum(1.0, np.abs(u))
    over = np.maximum(lim["u_lb"] - u, u - lim["u_ub"]) - tol_u
    result("bounds", over.ravel(), [f"t = {ti:.2f} s {c}" for ti in t for c in INPUTS])
    step = lim["u_rate_per_s"] * (cycle_s + dt_s)
    du = np.abs(np.diff(u, axis=0)) - step - tol_u[1:]
    result("rates", du.ravel(), [f"t = {ti:.2f} s {c}" for ti in t[1:] for c in INPUTS])
    ground = min(0.0, float(lim["x_lb"][2]))
    viol = [ground - z]
    labels = [f"t = {ti:.2f} s below the ground ({ground:g} m)" for ti in t]
    flying = mode == "override"
    starts = np.flatnonzero(flying & ~np.r_[False, flying[:-1]])
    for s in starts.tolist():  # each override: its samples up to the next pilot sample
        end = s + int(np.argmax(~flying[s:])) if (~flying[s:]).any() else len(t)
        z_lo, z_hi = float(lim["x_lb"][2]), float(lim["x_ub"][2])
        if z_lo <= z[s] <= z_hi:
            seg = z[s:end]
            tol = REL_TOL * np.maximum(1.0, np.abs(seg))
            viol.append(np.maximum(z_lo - seg, seg - z_hi) - tol)
            labels += [f"t = {ti:.2f} s outside the altitude bounds (override)"
                       for ti in t[s:end]]
    result("altitude", np.concatenate(viol), labels)
    out["passed"] = all(v["passed"] for k, v in out.items() if isinstance(v, dict))
    return out
