"""International Standard Atmosphere, troposphere (0 to 11 km), written against a math backend.

All inputs and outputs are SI: altitude in m, temperature in K, pressure in Pa,
density in kg/m^3, speed of sound in m/s.
"""

from __future__ import annotations

from typing import Any

T0_K = 288.15
"""Sea-level temperature (K)."""
P0_PA = 101325.0
"""Sea-level pressure (Pa)."""
RHO0_KGPM3 = 1.225
"""Sea-level density (kg/m^3)."""
LAPSE_KPM = 0.0065
"""Tropospheric temperature lapse rate (K/m)."""
R_JPKGK = 287.05287
"""Specific gas constant of dry air (J/(kg K))."""
G0_MPS2 = 9.80665
"""Standard gravity (m/s^2)."""
KAPPA = 1.4
"""Ratio of specific heats of air."""
_EXPONENT = G0_MPS2 / (R_JPKGK * LAPSE_KPM)  # 5.2559


def temperature_K(z_m: Any) -> Any:
    """Static temperature (K) at geometric altitude ``z_m`` (m)."""
    return T0_K - LAPSE_KPM * z_m


def pressure_ratio(z_m: Any) -> Any:
    """Static pressure over sea-level pressure (dimensionless) at ``z_m`` (m)."""
    return (temperature_K(z_m) / T0_K) ** _EXPONENT


def density_kgpm3(z_m: Any) -> Any:
    """Air density (kg/m^3) at ``z_m`` (m)."""
    return RHO0_KGPM3 * (temperature_K(z_m) / T0_K) ** (_EXPONENT - 1.0)


def speed_of_sound_mps(z_m: Any, sqrt: Any) -> Any:
    """Speed of sound (m/s) at ``z_m`` (m); ``sqrt`` comes from the math backend."""
    return sqrt(KAPPA * R_JPKGK * temperature_K(z_m))
