"""NumPy simulation helpers: discrete propagation and trim."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from avoidopt.aircraft.backend import casadi_backend, numpy_backend
from avoidopt.aircraft.data import AircraftData
from avoidopt.aircraft.dynamics import f, step

_NP = numpy_backend()


def simulate_held(
    ac: AircraftData,
    x0: np.ndarray,
    inputs: np.ndarray,
    dt_s: float,
    method: str,
) -> np.ndarray:
    """Propagate the discrete dynamics from ``x0`` under the inputs, one row per interval.

    Args:
        ac: Aircraft.
        x0: Initial state (6,), SI units.
        inputs: Inputs (N, 3), each held over one interval of ``dt_s`` seconds.
        dt_s: Interval length (s).
        method: Integrator name.

    Returns:
        States (N + 1, 6).
    """

    def rhs(x, u):
        return f(ac, x, u, _NP)

    xs = [np.asarray(x0, dtype=float)]
    for u in np.asarray(inputs, dtype=float):
        xs.append(np.array(step(rhs, xs[-1], u, dt_s, method), dtype=float))
    return np.vstack(xs)


TRIM_GUESS = (0.05, 0.3)
"""Where the trim's Newton iteration starts: angle of attack (rad), throttle."""


@lru_cache(maxsize=8)
def _trim_rootfinder(ac: AircraftData) -> Any:
    """CasADi's Newton root finder of (gamma_dot, V_dot) = 0 in (alpha, throttle).

    Its parameter is the state (6) and the bank angle (rad); the Jacobian is CasADi's exact
    one. (CasADi is loaded for the solve anyway; SciPy's ``fsolve`` would load
    ``scipy.optimize``, 0.2-0.3 s of a fresh ``avoidopt solve``.)
    """
    import casadi as ca

    v, p = ca.SX.sym("v", 2), ca.SX.sym("p", 7)
    d = f(ac, [p[i] for i in range(6)], [v[0], p[6], v[1]], casadi_backend())
    residual = ca.Function("trim_residual", [v, p], [ca.vertcat(d[3], d[5])])
    return ca.rootfinder("trim", "newton", residual, {"error_on_fail": False})


def trim(ac: AircraftData, x: np.ndarray, mu_rad: float) -> tuple[float, float]:
    """Angle of attack (rad) and throttle giving gamma_dot = V_dot = 0 at ``x`` and bank ``mu_rad``.

    Raises:
        ValueError: When no trim exists (for example the throttle it needs is outside [0, 1]).
    """
    x = np.asarray(x, dtype=float)
    rootfinder = _trim_rootfinder(ac)
    sol = np.asarray(rootfinder(TRIM_GUESS, np.r_[x, mu_rad])).ravel()
    stats = rootfinder.stats()
    where = (f"no trim at z={x[2]:.0f} m, V={x[5]:.1f} m/s, gamma {np.degrees(x[3]):.1f} deg, "
             f"bank {np.degrees(mu_rad):.1f} deg")
    if not stats["success"] or not np.all(np.isfinite(sol)):
        raise ValueError(f"{where} (Newton: {stats['return_status']})")
    if not 0.0 <= sol[1] <= 1.0:
        raise ValueError(f"{where}: it needs throttle {sol[1]:.2f}, outside [0, 1]")
    return float(sol[0]), float(sol[1])


def trim_level(ac: AircraftData, z_m: float, V_mps: float) -> tuple[float, float]:
    """Angle of attack (rad) and throttle for steady wings-level flight at ``z_m``, ``V_mps``."""
    return trim(ac, np.array([0.0, 0.0, z_m, 0.0, 0.0, V_mps]), 0.0)


def fly(ac: AircraftData, x0: np.ndarray, u: np.ndarray | Callable[[float, np.ndarray],
                                                                 np.ndarray],
        duration_s: float, t_eval: np.ndarray | None = None,
        wind_mps: np.ndarray | None = None,
        thrust_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Fly the continuous equations of motion from ``x0``.

    Integrated with SciPy's ``solve_ivp`` (RK45, rtol 1e-10): this is the "true" aircraft
    of the simulations, not the optimiser's discretisation.

    Args:
        ac: Aircraft.
        x0: Initial state (6,), SI units.
        u: Input (3,) held throughout, or a feedback law ``u(t, x)`` (t from 0, s).
        duration_s: Flight time (s), >= 0.
        t_eval: Times in [0, duration_s] (s) at which to report the state; default the end.
        wind_mps: Constant wind (3,) added to the position rates (m/s); default none.
        thrust_factor: True thrust over the modelled thrust (a model mismatch).

    Returns:
        ``(t, X)``: the times (s) and states (len(t), 6); the last row is the state at
        ``duration_s`` when ``t_eval`` is omitted.
    """
    x0 = np.asarray(x0, float)
    t_eval = np.array([duration_s]) if t_eval is None else np.asarray(t_eval, float)
    if duration_s <= 0.0:
        return np.zeros(1), x0[None, :].copy()
    path = flight_path(ac, x0, u, duration_s, wind_mps, thrust_factor)
    return t_eval, path(t_eval).T


def flight_path(ac: AircraftData, x0: np.ndarray,
                u: np.ndarray | Callable[[float, np.ndarray], np.ndarray], duration_s: float,
                wind_mps: np.ndarray | None = None,
                thrust_factor: float = 1.0) -> Callable[[np.ndarray], np.ndarray]:
    """The continuous path of :func:`fly` as a function: times (s) -> states (6, len(t))."""
    from scipy.integrate import solve_ivp

    held = None if callable(u) else np.asarray(u, float)
    wind = np.zeros(3) if wind_mps is None else np.asarray(wind_mps, float)
    gain = np.array([1.0, 1.0, thrust_factor])

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        ut = held if held is not None else np.asarray(u(t, x), float)
        d = np.asarray(f(ac, x, ut * gain, _NP), float)
        d[:3] += wind
        return d

    sol = solve_ivp(rhs, (0.0, max(duration_s, 1e-12)), np.asarray(x0, float), rtol=1e-10,
                    atol=1e-8, dense_output=True)
    return sol.sol
