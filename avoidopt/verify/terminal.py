"""The terminal state's steady flight: Eq. (21), and whether it stays off the ground forever.

The terminal ray is the steady flight from x_N under u_f. The PVs are checked along it
elsewhere (:mod:`avoidopt.verify.clearance`); here, its premise. A ray that descends meets
the ground however high it starts, so "safe forever after" needs gamma_N >= 0: a scenario
that lets the plan end descending (``terminal_gamma_min_deg < 0``, an approach) gets a plan
that is safe over its horizon only, and this check says when its ray reaches the ground.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.verify.eom import PointMass

STEADY_TOL = 1e-5
"""Largest |gamma_dot| (rad/s), |chi_dot| (rad/s) and |V_dot| (m/s^2) of steady flight."""
DESCENT_TOL_RAD = 1e-6
"""Steepest descent (rad) taken as level: Ipopt's bound tolerance on gamma_N >= 0 is 1e-8;
1e-6 rad from 100 m reaches the ground after 9 days of flight."""


def steady(record: dict[str, Any], aircraft: dict[str, Any],
           ground_m: float | None = None) -> dict[str, Any]:
    """Eq. (21) at the terminal state under the terminal input, and where the ray goes.

    ``climb_mps``: the steady flight's vertical speed, V sin(gamma_N) (a gamma off by 2 pi
    or a negative airspeed cannot hide a descent from it); ``reaches_ground_s``: when that
    flight reaches the ground (s after t_f; None if it never does), the ground being
    ``ground_m`` (a scenario's, when one is given), else ``min(0, z_min)`` of the record's
    limits. Passed when every rate is within :data:`STEADY_TOL`, the airspeed is positive,
    |gamma_N| < 90 deg, x_N is not below the ground and the flight does not descend.
    """
    tr = record["trajectory"]
    x_N = np.array([tr[k][-1] for k in ("xc", "yc", "zc", "gamma", "chi", "V")], float)
    u_f = np.asarray(record["terminal_input"], float)
    rates = PointMass(aircraft).rates(x_N, u_f)[3:]
    if ground_m is None:
        lows = (record.get("limits") or {}).get("x_lb") or []
        floors = [row[2] for row in lows if isinstance(row, list) and len(row) > 2
                  and row[2] is not None]
        ground_m = min([0.0, *floors])
    climb = float(x_N[5] * np.sin(x_N[3]))
    flight = bool(x_N[5] > 0.0 and abs(x_N[3]) < 0.5 * np.pi)  # a state an aircraft flies
    descends = climb < -DESCENT_TOL_RAD * abs(x_N[5]) or not flight
    above = bool(x_N[2] >= ground_m)
    return {"gamma_dot_rps": float(rates[0]), "chi_dot_rps": float(rates[1]),
            "V_dot_mps2": float(rates[2]), "tolerance": STEADY_TOL,
            "gamma_N_rad": float(x_N[3]), "climb_mps": climb, "flying": flight,
            "ground_m": float(ground_m), "above_ground": above,
            "reaches_ground_s": (0.0 if not above else
                                 float((x_N[2] - ground_m) / -climb) if climb < 0 else None),
            "passed": bool(np.all(np.abs(rates) <= STEADY_TOL)) and not descends and above}
