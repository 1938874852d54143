"""Receding-horizon outer loop: pilots, trigger, override, episodes."""

from avoidopt.control.loop import Episode, Plan, Simulator, is_feasible, simulate
from avoidopt.control.pilot import ConstantPilot, Pilot, PursuitPilot, SchedulePilot, make_pilot

__all__ = ["ConstantPilot", "Episode", "Pilot", "Plan", "PursuitPilot", "SchedulePilot",
           "Simulator", "is_feasible", "make_pilot", "simulate"]
