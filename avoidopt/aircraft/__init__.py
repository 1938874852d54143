"""Aircraft: ISA atmosphere, aerodynamics, thrust and the 3-DOF equations of motion."""

from avoidopt.aircraft.data import AircraftData, builtin_aircraft_ids, load_aircraft
from avoidopt.aircraft.dynamics import INPUT_NAMES, INTEGRATORS, STATE_NAMES, f, step
from avoidopt.aircraft.simulate import simulate_held, trim, trim_level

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
