"""Receding-horizon outer loop: pilots, trigger, override, episodes.

Rooms: :mod:`~avoidopt.control.plan` (plans and the flown path),
:mod:`~avoidopt.control.episode` (the episode record), :mod:`~avoidopt.control.budget`
(a cycle's deadline), :mod:`~avoidopt.control.solves` (a cycle's solves and fallbacks),
:mod:`~avoidopt.control.race` (a second guess raced in a helper),
:mod:`~avoidopt.control.flight` (the threat test and the true aircraft) and
:mod:`~avoidopt.control.loop` (the loop itself).
"""

from avoidopt.control.episode import Episode
from avoidopt.control.loop import Simulator, simulate
from avoidopt.control.pilot import ConstantPilot, Pilot, PursuitPilot, SchedulePilot, make_pilot
from avoidopt.control.plan import Plan, is_feasible

__all__ = ["ConstantPilot", "Episode", "Pilot", "Plan", "PursuitPilot", "SchedulePilot",
           "Simulator", "is_feasible", "make_pilot", "simulate"]
