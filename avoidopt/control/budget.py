"""What one cycle's solves may spend, and what each needs beside Ipopt."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from avoidopt.solution import Solution

RESERVE_WINDOW = 20
"""Solves over which :meth:`Reserve.seconds` takes its largest figures."""
RESERVE_DEFAULT_S = (0.02, 0.01)
"""Time outside Ipopt and time of one iteration (s) assumed before any solve was timed."""
RESERVE_MAX_SHARE = 0.1
"""Largest share of the deadline the reserve takes. A solve that rebuilt its model (a
culled PV came within reach) spent seconds outside Ipopt once; uncapped, the next
:data:`RESERVE_WINDOW` solves would have no time at all."""


@dataclass
class Budget:
    """What the solves of one cycle have, together: wall time or Ipopt iterations.

    Attributes:
        mode: ``wall``, ``iterations`` or ``none`` (``simulation.deadline``).
        seconds: The deadline (s) after the cycle's first solve starts.
        iterations: The iteration budget (``iterations`` mode).
    """

    mode: str
    seconds: float
    iterations: int
    reserve_s: float = 0.0
    """Wall time (s) each solve keeps back from Ipopt's limit for its work outside Ipopt
    (setting the state and guess, reading the result) and Ipopt's last iteration, which
    may end after the limit (:meth:`Reserve.seconds`)."""
    spent_s: float = 0.0
    spent_cpu_s: float = 0.0
    spent_iterations: int = 0
    answered: bool = False
    """The latest run of solves had its answer, a plan or a converged "no", before the
    deadline (:meth:`~avoidopt.control.solves.CycleSolver._in_turn`)."""

    @property
    def exhausted(self) -> bool:
        """Nothing left: a solve now would be late (less than its reserve is left)."""
        if self.mode == "iterations":
            return self.spent_iterations >= self.iterations
        return self.mode == "wall" and self.spent_s + self.reserve_s >= self.seconds

    @property
    def late(self) -> bool:
        """The solves so far overran the deadline."""
        if self.mode == "iterations":
            return self.spent_iterations >= self.iterations
        return self.spent_s > self.seconds

    def options(self, share: float = 1.0) -> dict[str, Any]:
        """Ipopt options that stop the next solve when ``share`` of what is left is spent."""
        if self.mode == "wall":
            left = share * (self.seconds - self.spent_s) - self.reserve_s
            return {"max_wall_time": max(left, 1e-3)}
        if self.mode == "iterations":
            return {"max_iter": max(int(share * (self.iterations - self.spent_iterations)), 1)}
        return {}

    def charge(self, wall_s: float, sol: Solution, cpu_s: float = 0.0) -> None:
        """Count a solve's wall time, the process's CPU time in it, and its iterations."""
        self.spent_s += wall_s
        self.spent_cpu_s += cpu_s
        self.spent_iterations += sol.iterations


class Reserve:
    """What a solve needs (s) beside Ipopt's limit, from the latest solves' clocks.

    Args:
        deadline_s: The cycle's deadline (s); the reserve is at most
            :data:`RESERVE_MAX_SHARE` of it.
    """

    def __init__(self, deadline_s: float):
        self.deadline_s = deadline_s
        # the latest solves' time outside Ipopt and time per iteration (s)
        self._outside_s: deque[float] = deque(maxlen=RESERVE_WINDOW)
        self._iteration_s: deque[float] = deque(maxlen=RESERVE_WINDOW)

    def seconds(self) -> float:
        """The largest time outside Ipopt plus the largest time per iteration.

        Over the last :data:`RESERVE_WINDOW` solves, at most :data:`RESERVE_MAX_SHARE` of
        the deadline.
        """
        outside = max(self._outside_s, default=RESERVE_DEFAULT_S[0])
        iteration = max(self._iteration_s, default=RESERVE_DEFAULT_S[1])
        return min(outside + iteration, RESERVE_MAX_SHARE * self.deadline_s)

    def note(self, wall_s: float, sol: Solution) -> None:
        """Note a solve's wall time beside Ipopt's."""
        ipopt_s = sol.timings["solve_s"]
        self._outside_s.append(max(wall_s - ipopt_s, 0.0))
        if sol.iterations > 0:
            self._iteration_s.append(ipopt_s / sol.iterations)
