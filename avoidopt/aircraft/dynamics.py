"""The 3-DOF point-mass equations of motion (paper Eq. 1a-1f) and their discretisations.

State ``x = [xc_m, yc_m, zc_m, gamma_rad, chi_rad, V_mps]`` (positions in m, angles in rad,
true airspeed in m/s); input ``u = [alpha_rad, mu_rad, throttle]`` with thrust
``T = throttle * T_max(z, V)`` (N).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from avoidopt.aircraft import atmosphere as isa
from avoidopt.aircraft.backend import MathBackend
from avoidopt.aircraft.data import AircraftData

STATE_NAMES = ("xc", "yc", "zc", "gamma", "chi", "V")
"""State components: positions (m), flight-path and heading angles (rad), airspeed (m/s)."""
INPUT_NAMES = ("alpha", "mu", "throttle")
"""Input components: angle of attack (rad), bank angle (rad), throttle (0..1)."""
INTEGRATORS = ("euler", "rk2", "rk4")
"""Explicit integrators available for the shooting intervals."""


def max_thrust_n(ac: AircraftData, z_m: Any, V_mps: Any, bk: MathBackend) -> Any:
    """Maximum total thrust (N) at altitude ``z_m`` (m) and true airspeed ``V_mps`` (m/s).

    Bartel & Young (2008), Eq. 11-14, the take-off rating lapse with Mach number and
    pressure ratio, as used by OpenAP; smooth in both arguments.
    """
    e = ac.engine
    bpr = e.bypass_ratio
    mach = V_mps / isa.speed_of_sound_mps(z_m, bk.sqrt)
    dp = isa.pressure_ratio(z_m)
    g0 = 0.0606 * bpr + 0.6337
    a = -0.4327 * dp**2 + 1.3855 * dp + 0.0472
    zf = 0.9106 * dp**3 - 1.7736 * dp**2 + 1.8697 * dp
    xf = 0.1377 * dp**3 - 0.4374 * dp**2 + 1.3003 * dp
    coef_m = 0.377 * (1 + bpr) / ((1 + 0.82 * bpr) * g0) ** 0.5
    coef_m2 = 0.23 + 0.19 * bpr**0.5
    ratio = a - coef_m * zf * mach + coef_m2 * xf * mach**2
    return ratio * e.max_thrust_n * e.count


def lift_drag_n(ac: AircraftData, z_m: Any, V_mps: Any, alpha_rad: Any) -> tuple[Any, Any]:
    """Lift and drag (N) from the linear lift curve and the parabolic drag polar."""
    aero = ac.aerodynamics
    qs = 0.5 * isa.density_kgpm3(z_m) * V_mps**2 * ac.wing_area_m2
    cl = aero.cl0 + aero.cl_alpha_per_rad * alpha_rad
    cd = aero.cd0 + aero.k_induced * cl**2
    return qs * cl, qs * cd


def f(ac: AircraftData, x: Sequence[Any], u: Sequence[Any], bk: MathBackend) -> list[Any]:
    """Right-hand side of Eq. (1a)-(1f): the time derivative of the state."""
    _, _, z, gamma, chi, V = x
    alpha, mu, throttle = u
    m = ac.mass_kg
    g = isa.G0_MPS2
    T = throttle * max_thrust_n(ac, z, V, bk)
    L, D = lift_drag_n(ac, z, V, alpha)
    cg, sg = bk.cos(gamma), bk.sin(gamma)
    lift_total = L + T * bk.sin(alpha)
    return [
        V * cg * bk.cos(chi),
        V * cg * bk.sin(chi),
        V * sg,
        (lift_total * bk.cos(mu) - m * g * cg) / (m * V),
        lift_total * bk.sin(mu) / (m * V * cg),
        (T * bk.cos(alpha) - D - m * g * sg) / m,
    ]


Rhs = Callable[[Sequence[Any], Sequence[Any]], list[Any]]


def step(rhs: Rhs, x: Sequence[Any], u: Sequence[Any], dt_s: float, method: str) -> list[Any]:
    """One explicit integration step of length ``dt_s`` (s) with ``u`` held constant.

    Args:
        rhs: ``rhs(x, u)`` returning the state derivative.
        x: State at the start of the step.
        u: Input held over the step.
        dt_s: Step length (s).
        method: ``euler``, ``rk2`` (explicit midpoint) or ``rk4``.
    """

    def axpy(a: float, k: Sequence[Any]) -> list[Any]:
        return [xi + a * ki for xi, ki in zip(x, k, strict=True)]

    if method == "euler":
        return axpy(dt_s, rhs(x, u))
    if method == "rk2":
        k1 = rhs(x, u)
        return axpy(dt_s, rhs(axpy(dt_s / 2, k1), u))
    if method == "rk4":
        k1 = rhs(x, u)
        k2 = rhs(axpy(dt_s / 2, k1), u)
        k3 = rhs(axpy(dt_s / 2, k2), u)
        k4 = rhs(axpy(dt_s, k3), u)
        return [
            xi + dt_s / 6 * (a + 2 * b + 2 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)
        ]
    raise ValueError(f"unknown integrator {method!r}; choose one of {INTEGRATORS}")
