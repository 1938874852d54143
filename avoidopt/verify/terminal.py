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


def steady(record: dict[str, Any], aircraft: dict[str, Any]) -> dict[str, Any]:
    """Eq. (21) at the terminal state under the terminal input, and the ray's descent.

    ``gamma_N_rad``; ``reaches_ground_s``: when the steady flight from x_N reaches the
    ground (altitude ``min(0, z_min)``, s after t_f), None if it never does. Passed when
    every rate is within :data:`STEADY_TOL` and the flight does not descend.
    """
    tr = record["trajectory"]
    x_N = np.array([tr[k][-1] for k in ("xc", "yc", "zc", "gamma", "chi", "V")])
    u_f = np.asarray(record["terminal_input"], float)
    rates = PointMass(aircraft).rates(x_N, u_f)[3:]
    lows = ((record.get("limits") or {}).get("x_lb") or [[None] * 6])
    floors = [row[2] for row in lows if row and row[2] is not None]
    ground = min([0.0, *floors])
    sink = -x_N[5] * np.sin(x_N[3])  # m/s downwards
    descends = bool(x_N[3] < -DESCENT_TOL_RAD)
    return {"gamma_dot_rps": float(rates[0]), "chi_dot_rps": float(rates[1]),
            "V_dot_mps2": float(rates[2]), "tolerance": STEADY_TOL,
            "gamma_N_rad": float(x_N[3]), "ground_m": ground,
            "reaches_ground_s": float(max(x_N[2] - ground, 0.0) / sink) if descends else None,
            "passed": bool(np.all(np.abs(rates) <= STEADY_TOL)) and not descends}
