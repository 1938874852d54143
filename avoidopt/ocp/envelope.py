"""Extreme initial states: a flight envelope that starts wide enough and shrinks back.

A hostile pilot may trigger the system from outside the normal envelope (a steep bank or
dive, an overspeed). The paper (Section II.A) widens the envelope to contain the initial
point and shrinks it at an achievable rate back to the intended one; without that the
problem would be infeasible at node 0. Here each bound that x(t0) or u(t0) violates is
moved out to the initial value and back in at ``SHRINK_SHARE`` of the rate the model can
follow: the rate limits for the inputs and the flight-path angle, ``SPEED_RATE_MPS2`` for
the airspeed. State bounds start to shrink after ``STATE_LAG_S``: the inputs that turn a
state around are themselves rate limited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.ocp.data import OCPData

SHRINK_SHARE = 0.8
"""The envelope shrinks at this share of the largest rate, leaving room to follow it."""
SPEED_RATE_MPS2 = 1.0
"""Largest airspeed change (m/s^2) assumed achievable when coming back into the envelope."""
STATE_LAG_S = 2.0
"""Time (s) the widened state bounds hold before they shrink."""


@dataclass(frozen=True)
class Envelope:
    """Bounds per node and interval, SI units and rad.

    Attributes:
        x_lb, x_ub: State bounds (N + 1, 6) (node N holds the terminal bounds).
        u_lb, u_ub: Input bounds (N + 1, 3) (row N is the terminal input u_f).
        widened: Names of the states and inputs whose bounds were widened.
    """

    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    widened: tuple[str, ...]

    @property
    def speed_max_mps(self) -> float:
        """Largest airspeed bound (m/s) over the horizon (an overspeed start raises it)."""
        return float(np.max(self.x_ub[:, STATE_NAMES.index("V")]))


def _widen(lb: np.ndarray, ub: np.ndarray, start: float, rate: float,
           t: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Bounds containing ``start`` at t = 0 and coming back at ``rate`` per second."""
    if start > ub[0] and np.isfinite(ub[0]):
        return lb, np.maximum(ub, start - SHRINK_SHARE * rate * t), True
    if start < lb[0] and np.isfinite(lb[0]):
        return np.minimum(lb, start + SHRINK_SHARE * rate * t), ub, True
    return lb, ub, False


def envelope(data: OCPData, x0: np.ndarray, u0: np.ndarray) -> Envelope:
    """The bounds for a solve from ``x0``, ``u0`` (the nominal ones when both are inside)."""
    N, dt = data.N, data.dt_s
    t_node = np.arange(N + 1) * dt
    x_lb = np.vstack([np.tile(data.x_lb, (N, 1)), data.xN_lb])
    x_ub = np.vstack([np.tile(data.x_ub, (N, 1)), data.xN_ub])
    u_lb = np.tile(data.u_lb, (N + 1, 1))
    u_ub = np.tile(data.u_ub, (N + 1, 1))
    widened = []
    state_rates = {"gamma": data.gamma_rate_rps, "V": SPEED_RATE_MPS2}
    for s, rate in state_rates.items():
        n = STATE_NAMES.index(s)
        lo, hi, moved = _widen(x_lb[:, n], x_ub[:, n], float(x0[n]), rate,
                               np.maximum(t_node - STATE_LAG_S, 0.0))
        if moved:
            x_lb[:, n], x_ub[:, n] = lo, hi
            widened.append(s)
    t_input = t_node + dt  # input k must be reachable from u(t0) within k + 1 rate steps
    for n, c in enumerate(INPUT_NAMES):
        lo, hi, moved = _widen(u_lb[:, n], u_ub[:, n], float(u0[n]), float(data.u_rate[n]),
                               t_input)
        if moved:
            u_lb[:, n], u_ub[:, n] = lo, hi
            widened.append(c)
    return Envelope(x_lb, x_ub, u_lb, u_ub, tuple(widened))
