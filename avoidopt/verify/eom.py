"""The verifier's own equations of motion: written here from the paper, not imported.

The point-mass model of Eq. (1a)-(1f) with the International Standard Atmosphere
(troposphere), the lift curve and parabolic drag polar, and the Bartel-Young maximum-thrust
lapse, evaluated with NumPy from an aircraft data dictionary (the record's ``aircraft``
section or a model file's contents). A record's dynamics, its steady terminal flight and the
path between its nodes are checked with this code, so an error in the optimiser's model
cannot certify itself.

State ``[x_m, y_m, z_m, gamma_rad, chi_rad, V_mps]``, input ``[alpha_rad, mu_rad, throttle]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

GRAVITY_MPS2 = 9.80665
"""Standard gravity (m/s^2)."""
SEA_LEVEL_K = 288.15
"""ISA sea-level temperature (K)."""
SEA_LEVEL_KGPM3 = 1.225
"""ISA sea-level density (kg/m^3)."""
LAPSE_KPM = 0.0065
"""ISA tropospheric lapse rate (K/m)."""
GAS_CONSTANT = 287.05287
"""Specific gas constant of dry air (J/(kg K))."""
HEAT_RATIO = 1.4
"""Ratio of specific heats of air."""
FLOW_SUBSTEPS = 2
"""RK4 steps between two samples of :meth:`PointMass.flow`: 80 steps of 5 ms over a
0.4 s interval sampled 40 times. On the hemisphere, urban, trap and hostile-pilot plans
the positions differ from 32 steps per sample by at most 1.1e-11 m (8 steps: 1.4e-11 m),
in a quarter of the time of 8 (28 against 109 ms a record)."""


class PointMass:
    """Eq. (1a)-(1f) for one aircraft, from its data dictionary (SI units)."""

    def __init__(self, aircraft: dict[str, Any]):
        self.mass_kg = float(aircraft["mass_kg"])
        self.area_m2 = float(aircraft["wing_area_m2"])
        aero = aircraft["aerodynamics"]
        self.cl0 = float(aero["cl0"])
        self.cla = float(aero["cl_alpha_per_rad"])
        self.cd0 = float(aero["cd0"])
        self.k = float(aero["k_induced"])
        eng = aircraft["engine"]
        self.static_thrust_n = float(eng["max_thrust_n"]) * int(eng["count"])
        self.bpr = float(eng["bypass_ratio"])

    @staticmethod
    def _atmosphere(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Temperature ratio, density (kg/m^3) and speed of sound (m/s) at altitude ``z``."""
        theta = 1.0 - LAPSE_KPM * z / SEA_LEVEL_K
        n = GRAVITY_MPS2 / (GAS_CONSTANT * LAPSE_KPM)
        rho = SEA_LEVEL_KGPM3 * theta ** (n - 1.0)
        a = np.sqrt(HEAT_RATIO * GAS_CONSTANT * SEA_LEVEL_K * theta)
        return theta, rho, a

    def thrust_max_n(self, z: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Bartel & Young (2008) take-off-rating lapse with Mach number and pressure ratio."""
        theta, _, a = self._atmosphere(z)
        delta = theta ** (GRAVITY_MPS2 / (GAS_CONSTANT * LAPSE_KPM))  # pressure ratio
        mach = V / a
        b = self.bpr
        G0 = 0.0606 * b + 0.6337
        A = -0.4327 * delta**2 + 1.3855 * delta + 0.0472
        Z = 0.9106 * delta**3 - 1.7736 * delta**2 + 1.8697 * delta
        X = 0.1377 * delta**3 - 0.4374 * delta**2 + 1.3003 * delta
        lapse = (A - 0.377 * (1 + b) / np.sqrt((1 + 0.82 * b) * G0) * Z * mach
                 + (0.23 + 0.19 * np.sqrt(b)) * X * mach**2)
        return lapse * self.static_thrust_n

    def rates(self, x: np.ndarray, u: np.ndarray, wind_mps: np.ndarray | None = None,
              thrust_factor: float = 1.0) -> np.ndarray:
        """Time derivative of the state; ``x`` (..., 6), ``u`` (..., 3).

        ``wind_mps`` (3,) is added to the position rates (the air mass moves);
        ``thrust_factor`` scales the thrust (a true engine stronger or weaker than the model).
        """
        x, u = np.asarray(x, float), np.asarray(u, float)
        z, gam, chi, V = x[..., 2], x[..., 3], x[..., 4], x[..., 5]
        alpha, mu, tp = u[..., 0], u[..., 1], u[..., 2]
        _, rho, _ = self._atmosphere(z)
        q_s = 0.5 * rho * V**2 * self.area_m2
        cl = self.cl0 + self.cla * alpha
        lift, drag = q_s * cl, q_s * (self.cd0 + self.k * cl**2)
        thrust = thrust_factor * tp * self.thrust_max_n(z, V)
        m, g = self.mass_kg, GRAVITY_MPS2
        up = lift + thrust * np.sin(alpha)
        w = np.zeros(3) if wind_mps is None else np.asarray(wind_mps, float)
        return np.stack([
            V * np.cos(gam) * np.cos(chi) + w[0],
            V * np.cos(gam) * np.sin(chi) + w[1],
            V * np.sin(gam) + w[2],
            (up * np.cos(mu) - m * g * np.cos(gam)) / (m * V),
            up * np.sin(mu) / (m * V * np.cos(gam)),
            (thrust * np.cos(alpha) - drag - m * g * np.sin(gam)) / m,
        ], axis=-1)

    def step(self, x: np.ndarray, u: np.ndarray, dt_s: float, method: str,
             wind_mps: np.ndarray | None = None, thrust_factor: float = 1.0) -> np.ndarray:
        """One step of the named explicit scheme: ``euler``, ``rk2`` (midpoint) or ``rk4``."""
        def r(xx: np.ndarray) -> np.ndarray:
            return self.rates(xx, u, wind_mps, thrust_factor)

        k1 = r(x)
        if method == "euler":
            return x + dt_s * k1
        if method == "rk2":
            return x + dt_s * r(x + 0.5 * dt_s * k1)
        if method == "rk4":
            k2 = r(x + 0.5 * dt_s * k1)
            k3 = r(x + 0.5 * dt_s * k2)
            k4 = r(x + dt_s * k3)
            return x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        raise ValueError(f"unknown integrator {method!r}")

    def flow(self, x: np.ndarray, u: np.ndarray, dt_s: float | np.ndarray, samples: int,
             substeps: int = FLOW_SUBSTEPS, wind_mps: np.ndarray | None = None,
             thrust_factor: float = 1.0) -> np.ndarray:
        """The true path over one interval: ``samples + 1`` states from ``x`` to ``dt_s``.

        Classical RK4 with ``substeps`` steps between samples (see
        :data:`FLOW_SUBSTEPS`). ``x``, ``u`` and ``dt_s`` may carry a
        leading batch axis (``dt_s`` then shaped ``(n, 1)``); the result is
        ``(samples + 1, ..., 6)``.
        """
        h = np.asarray(dt_s, float) / (samples * substeps)
        cur = np.asarray(x, float)
        out = [cur]
        for _ in range(samples):
            for _ in range(substeps):
                cur = self.step(cur, u, h, "rk4", wind_mps, thrust_factor)
            out.append(cur)
        return np.array(out)
