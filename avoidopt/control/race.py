"""A second guess raced in the helper process beside the configured one."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from avoidopt.control.budget import Budget, Reserve
from avoidopt.control.plan import depth, is_answer, is_feasible
from avoidopt.control.second import STOP_LOOP, SecondGuess
from avoidopt.problem import AvoidanceProblem
from avoidopt.solution import Solution


class Solver(Protocol):
    """What a race needs of the loop's solver (:class:`~avoidopt.control.solves.CycleSolver`)."""

    problem: AvoidanceProblem
    second: SecondGuess | None
    reserve: Reserve


class Race:
    """The configured guess in this process and a second guess in the helper, at once.

    The second guess (``fallback``: state, input, time, guess, whether on the soft problem)
    is the latest plan shifted or the first fallback (:meth:`CycleSolver.solve
    <avoidopt.control.solves.CycleSolver.solve>`). Called like any attempt of
    :meth:`CycleSolver._in_turn <avoidopt.control.solves.CycleSolver._in_turn>`, with
    the configured guess's options;
    the second guess gets ``share`` of the budget as it stands at the start. The
    first to find a plan stops the other (``simulation.second_guess: process``). Returns
    the plan found, else the better answer of the two (:func:`depth`), else the
    configured guess's solution. Its ``init`` names both; where the helper's answer is
    returned, its ``solve_s`` is the wall time from the start until that answer was here.

    Attributes:
        helper_cpu_s: The helper's CPU time in the last call (s), where it was waited for.
    """

    def __init__(self, sim: Solver, configured: Callable[[dict[str, Any]], Solution],
                 fallback: tuple[np.ndarray, np.ndarray, float, Any, bool], share: float,
                 prefix: str, budget: Budget):
        self.sim, self.configured, self.fallback = sim, configured, fallback
        self.share, self.prefix, self.budget = share, prefix, budget
        self.helper_cpu_s = 0.0

    def __call__(self, options: dict[str, Any]) -> Solution:
        """Solve both guesses; ``options``: the configured guess's Ipopt options."""
        sim, second = self.sim, self.sim.second
        assert second is not None
        x, u, t0_s, guess, soft = self.fallback
        problem = sim.problem
        start = time.perf_counter()
        self.helper_cpu_s = 0.0
        theirs = self.prefix + guess.label
        try:
            second.start(x, u, t0_s, guess, soft, self.budget.options(self.share))
        except (OSError, RuntimeError) as exc:
            return self._alone(options, f"{theirs} (not started: {exc}) beside ")
        problem.stop = second.flags[STOP_LOOP:STOP_LOOP + 1]
        try:
            sol = self.configured(options)
        finally:
            problem.stop = None
        sim.reserve.note(time.perf_counter() - start, sol)
        if is_feasible(sol):
            second.stop()  # its answer is read before the helper's next solve
            sol.init = f"{theirs} (stopped) beside {sol.init}"
            return sol
        try:
            answer = second.answer()
        except (OSError, RuntimeError) as exc:
            sim.second = None
            sol.init = f"{theirs} (no answer: {exc}) beside {sol.init}"
            return sol
        self.helper_cpu_s = answer.cpu_s
        if answer.result is None:
            sol.init = f"{theirs} ({answer.error}) beside {sol.init}"
            return sol
        solved = problem.soft_twin if soft else problem
        other = solved.adopt(answer.result, answer.label, answer.key, x, u, t0_s,
                             answer.held)
        if other is None:
            sol.init = f"{theirs} (another NLP: not used) beside {sol.init}"
            return sol
        other.timings["solve_s"] = time.perf_counter() - start
        if rank(other) <= rank(sol):
            other.init = f"{sol.init} ({sol.status}, {sol.iterations} it) beside " \
                f"{self.prefix}{other.init}"
            return other
        sol.init = f"{theirs} ({other.status}, {other.iterations} it) beside {sol.init}"
        return sol


    def _alone(self, options: dict[str, Any], note: str) -> Solution:
        """The configured guess without the helper, which is given up for the episode."""
        self.sim.second = None
        start = time.perf_counter()
        sol = self.configured(options)
        self.sim.reserve.note(time.perf_counter() - start, sol)
        sol.init = note + sol.init
        return sol


def rank(sol: Solution) -> tuple[bool, float]:
    """Orders the outcomes of one cycle's solves: answers first, then by :func:`depth`."""
    return (False, depth(sol)) if is_answer(sol) else (True, np.inf)
