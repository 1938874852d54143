"""Pilot models for the receding-horizon simulation: who flies before the override."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from avoidopt.aircraft.simulate import trim
from avoidopt.ocp.data import OCPData
from avoidopt.scenario.simulation import (
    ConstantPilotSpec,
    PursuitPilotSpec,
    SchedulePilotSpec,
)
from avoidopt.shapes import CanonicalPV


class Pilot(Protocol):
    """A pilot: the input commanded at time ``t_s`` in state ``x``."""

    def command(self, t_s: float, x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Input (3,): alpha (rad), mu (rad), throttle; ``u_prev`` is the input flown so far."""
        ...


class ConstantPilot:
    """Holds one input throughout: the paper's reference (pilot's input held)."""

    def __init__(self, u: np.ndarray):
        self.u = np.asarray(u, float).copy()

    def command(self, t_s: float, x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The held input."""
        return self.u.copy()


def _trimmed(data: OCPData, x: np.ndarray, mu_rad: float, fallback: np.ndarray) -> np.ndarray:
    """alpha, mu, throttle holding gamma and V at ``x`` with bank ``mu_rad``, else ``fallback``."""
    try:
        alpha, throttle = trim(data.aircraft, x, mu_rad)
    except ValueError:
        return np.array([fallback[0], mu_rad, fallback[2]])
    return np.array([alpha, mu_rad, throttle])


class SchedulePilot:
    """Piecewise-constant inputs from a time schedule.

    Entry fields that are omitted keep the previous entry's value; where no entry has
    set angle of attack or throttle yet, they are trimmed at the current state and bank
    (a pilot holding flight-path angle and speed).
    """

    def __init__(self, spec: SchedulePilotSpec, data: OCPData):
        self.data = data
        self.entries = spec.inputs

    def command(self, t_s: float, x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Input of the latest entry at or before ``t_s``."""
        mu = alpha = throttle = None
        for e in self.entries:
            if e.t_s > t_s + 1e-9:
                break
            mu = e.mu_deg if e.mu_deg is not None else mu
            alpha = e.alpha_deg if e.alpha_deg is not None else alpha
            throttle = e.throttle if e.throttle is not None else throttle
        mu_rad = float(u_prev[1]) if mu is None else float(np.radians(mu))
        u = _trimmed(self.data, x, mu_rad, u_prev)
        if alpha is not None:
            u[0] = np.radians(alpha)
        if throttle is not None:
            u[2] = throttle
        return u


class PursuitPilot:
    """A hostile pilot steering at a PV: pursuit guidance towards an aim point.

    Bank is proportional to the heading error towards the aim point, angle of attack is
    the trim value plus a term proportional to the flight-path-angle error, throttle is
    trimmed; all within the input bounds.
    """

    def __init__(self, spec: PursuitPilotSpec, data: OCPData, target: CanonicalPV):
        self.spec = spec
        self.data = data
        self.target = target
        self.offset = np.asarray(spec.aim_offset_m, float)

    def aim_point(self, t_s: float) -> np.ndarray:
        """Where the pilot aims at time ``t_s`` (m)."""
        return self.target.center + t_s * self.target.velocity + self.offset

    def command(self, t_s: float, x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Bank towards the aim point, pitch towards its height."""
        d = self.aim_point(t_s) - x[:3]
        chi_err = (np.arctan2(d[1], d[0]) - x[4] + np.pi) % (2 * np.pi) - np.pi
        mu = float(np.clip(self.spec.bank_per_heading_error * chi_err,
                           self.data.u_lb[1], self.data.u_ub[1]))
        gamma_aim = float(np.arctan2(d[2], np.hypot(d[0], d[1])))
        gamma_aim = float(np.clip(gamma_aim, self.data.x_lb[3], self.data.x_ub[3]))
        u = _trimmed(self.data, x, mu, u_prev)
        u[0] += self.spec.alpha_per_path_error * (gamma_aim - x[3])
        return np.clip(u, self.data.u_lb, self.data.u_ub)


def make_pilot(spec: ConstantPilotSpec | SchedulePilotSpec | PursuitPilotSpec, data: OCPData,
               pvs: tuple[CanonicalPV, ...]) -> Pilot:
    """The pilot a scenario's ``simulation.pilot`` describes (``data.u0`` for a constant one)."""
    if isinstance(spec, SchedulePilotSpec):
        return SchedulePilot(spec, data)
    if isinstance(spec, PursuitPilotSpec):
        target = next(pv for pv in pvs if pv.name == spec.target)  # checked at load
        return PursuitPilot(spec, data, target)
    return ConstantPilot(data.u0)
