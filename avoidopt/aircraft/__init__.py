"""Aircraft: ISA atmosphere, aerodynamics, thrust and the 3-DOF equations of motion.

The simulation helpers (``trim``: CasADi's Newton root finder; ``simulate_held``) load on
first use, so that reading a scenario's aircraft data imports neither CasADi nor SciPy.
"""

from __future__ import annotations

from typing import Any

from avoidopt.aircraft.data import AircraftData, builtin_aircraft_ids, load_aircraft
from avoidopt.aircraft.dynamics import INPUT_NAMES, INTEGRATORS, STATE_NAMES, f, step

_SIMULATE = ("simulate_held", "trim", "trim_level")

__all__ = [
    "AircraftData",
    "INPUT_NAMES",
    "INTEGRATORS",
    "STATE_NAMES",
    "builtin_aircraft_ids",
    "f",
    "load_aircraft",
    "simulate_held",
    "step",
    "trim",
    "trim_level",
]


def __getattr__(name: str) -> Any:
    if name in _SIMULATE:
        from avoidopt.aircraft import simulate

        return getattr(simulate, name)
    raise AttributeError(f"module 'avoidopt.aircraft' has no attribute {name!r}")
