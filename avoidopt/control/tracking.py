"""The inner loop: a simple feedback tracker of the plan on the true aircraft.

The planner's model is the point-mass model without wind; the true aircraft of a
simulation may have a constant wind and a thrust mismatch (``simulation.tracking``). The
tracker adds to the plan's inputs proportional corrections on the climb angle and course
of the ground velocity (measured, as by satellite navigation) and on airspeed, whose
commands are in turn corrected by the height, cross-track and
along-track position errors against the plan's continuous path, proportional plus a
sampled integral (updated once per interval), so that a steady wind leaves no offset.
"""

from __future__ import annotations

import numpy as np

from avoidopt.ocp.data import OCPData
from avoidopt.scenario.simulation import Tracking


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


class FeedbackTracker:
    """Input (3,) that steers the true state ``x`` towards the plan's ``x_ref``."""

    MAX_PATH_CORRECTION_RAD = 0.2
    """Limit on the flight-path-angle and heading corrections from position errors."""

    def __init__(self, spec: Tracking, data: OCPData):
        self.spec = spec
        self.data = data
        self.integral = np.zeros(3)  # (along, left, up) position error times time, m s

    def reset(self) -> None:
        """Forget the integral (a new plan starts)."""
        self.integral[:] = 0.0

    def _errors(self, x_ref: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Position error (along, left, up) of ``x`` against ``x_ref`` in the plan's frame (m)."""
        chi_r = x_ref[4]
        dp = x_ref[:3] - x[:3]
        return np.array([dp[0] * np.cos(chi_r) + dp[1] * np.sin(chi_r),
                         -dp[0] * np.sin(chi_r) + dp[1] * np.cos(chi_r), dp[2]])

    def accumulate(self, x_ref: np.ndarray, x: np.ndarray, dt_s: float) -> None:
        """Add the current position error over ``dt_s`` seconds to the integral."""
        self.integral += self._errors(x_ref, x) * dt_s

    def input(self, x_ref: np.ndarray, u_ref: np.ndarray, x: np.ndarray,
              wind_mps: np.ndarray) -> np.ndarray:
        """The plan's input ``u_ref`` plus the feedback corrections, within the bounds.

        ``wind_mps`` is the wind the aircraft measures (ground minus air velocity, m/s).
        """
        k = self.spec
        gamma_r, chi_r, V_r = x_ref[3], x_ref[4], x_ref[5]
        g, c, V = x[3], x[4], x[5]
        ground = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
        ground = ground + np.asarray(wind_mps, float)
        course = float(np.arctan2(ground[1], ground[0]))
        climb = float(np.arctan2(ground[2], np.hypot(ground[0], ground[1])))
        # PI on position: P at path_gain, I at path_gain^2 / 4 (critically damped pair)
        e = k.path_gain_per_s * self._errors(x_ref, x) + k.path_gain_per_s**2 / 4 * self.integral
        lim = self.MAX_PATH_CORRECTION_RAD
        gamma_cmd = gamma_r + np.clip(e[2] / V_r, -lim, lim)
        chi_cmd = chi_r + np.clip(e[1] / V_r, -lim, lim)
        V_cmd = V_r + e[0]
        u = np.array([
            u_ref[0] + k.angle_gain * (gamma_cmd - climb),
            u_ref[1] + k.bank_gain * _wrap(chi_cmd - course),
            u_ref[2] + k.speed_gain_per_mps * (V_cmd - x[5]),
        ])
        return np.clip(u, self.data.u_lb, self.data.u_ub)
