"""The solves of one cycle: the configured guess, then fallbacks, within a budget.

A guess that fails is a bad guess, not a missing plan: after the configured guess the
loop tries :data:`FALLBACK_GUESSES` in turn while the cycle's :class:`Budget` lasts, on
the least-penetration problem or the hard one (:meth:`CycleSolver.solve`); the
last-chance probe asks whether a plan exists one cycle on (:meth:`CycleSolver.probe`).
With a helper process a second guess races the configured one (:class:`Race`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from avoidopt.control.budget import Budget, Reserve
from avoidopt.control.plan import depth, is_answer, is_feasible
from avoidopt.control.race import Race
from avoidopt.control.second import SecondGuess
from avoidopt.errors import InputError
from avoidopt.guess import Reference, Shift, Turn
from avoidopt.problem import AvoidanceProblem
from avoidopt.records.guess import as_guess
from avoidopt.scenario.simulation import Simulation
from avoidopt.solution import Solution

FIRST_FALLBACK_SHARE = 0.5
"""Share of what is left that the first fallback may use (the others split the rest
equally): its converged "no" is the cycle's definite answer, the later ones look for a
plan or a smaller penetration."""

FALLBACK_GUESSES = (Reference(), Turn(1), Turn(-1))
"""Tried in turn after the configured guess fails. Measured on randomised four-cylinder
traps: where the reference and the shift end infeasible (94-1958 iterations), a turn
either way solves in 17-101. On 111 states of 21 trap episodes where the configured
guess failed, the least-penetration problem from these starts found a plan in the same
64 states as the hard problem (objectives within 0.002), in 20 iterations (median; at
most 48, 0.24 s) against 15 (at most 410, 4.6 s); in the other 47 it converged to a
"no" in 31-38 iterations (at most 109, 0.56 s) where the hard problem ran on for 200
(up to the 1,000 allowed, 23 s)."""

READY_STATE_TOL = np.array([1e-2, 1e-2, 1e-2, 1e-5, 1e-5, 1e-3])
"""How close (m, m, m, rad, rad, m/s) a cycle's predicted state must be to the start of
the plan the previous cycle's probe found for that plan to count as found from it."""

PROBE_HARD_ITERATIONS = 40
"""Iterations the soft probe gives the hard problem from the shifted plan first. Where
the plan in hand still works one cycle on, the shift from it converged in 17 to 33 over a
sample of the trap campaign; where it does not, it ran to hundreds without an answer."""


class CycleSolver:
    """Solves a problem cycle after cycle, each from its own state, within deadlines.

    Args:
        problem: The compiled problem.
        settings: Episode settings (guess, fallback, deadline, trigger probe).
        init: Initial guess of each solve (default: the settings' ``init``).

    Attributes:
        latest: The newest feasible solve, for shift starts.
        ready: The plan the last cycle's probe found in time, for the next cycle.
        second: The helper process racing a second guess, or None.
        reserve: What each solve needs beside Ipopt's limit (:class:`Reserve`).
    """

    def __init__(self, problem: AvoidanceProblem, settings: Simulation, init: str | None = None):
        self.problem = problem
        self.settings = settings
        self.init = init or settings.init
        self.tf_s = problem.scene.N * problem.scene.dt_s
        self.latest: Solution | None = None
        self.ready: Solution | None = None
        self.second: SecondGuess | None = None
        self.reserve = Reserve(settings.deadline_time_s)
        self.startups: list[dict[str, Any]] = []
        """Each start-up solve (``simulation.startup``): its ``t0_s`` and guess, and when it
        came back (``back_s``, the cycle's plan time) with its status and wall time."""
        self._startup_plan: Solution | None = None
        self._stopping = False  # the start-up running was told to stop

    def budget(self) -> Budget:
        """A fresh budget for one cycle's solves (``simulation.deadline*``)."""
        st = self.settings
        return Budget(st.deadline, st.deadline_time_s, st.deadline_iterations,
                      reserve_s=self.reserve.seconds() if st.deadline == "wall" else 0.0)

    def _shifted(self, t0_s: float, duals: bool = False) -> Shift | None:
        """The latest feasible plan shifted to ``t0_s``, if it reaches that far."""
        prev = self.latest
        if prev is not None and 0.0 < t0_s - prev.t0_s <= self.tf_s:
            return Shift(prev, t0_s - prev.t0_s, duals=duals)
        return None

    def _first_guess(self, t0_s: float) -> Any:
        """The configured guess: the latest feasible plan shifted, or ``init`` by name."""
        if self.init in ("shift", "shift-duals"):
            return self._shifted(t0_s, duals=self.init == "shift-duals") or Reference()
        return as_guess(self.init)

    def _hard(self, x: np.ndarray, u: np.ndarray, t0_s: float,
              guess: Any) -> Callable[[dict[str, Any]], Solution]:
        # the loop decides what a failed solve means: no soft fallback inside the solve
        return lambda options: self.problem.solve(x0=x, u0=u, init=guess, t0_s=t0_s,
                                                  soft_fallback=False, options=options)

    def _soft(self, x: np.ndarray, u: np.ndarray, t0_s: float,
              guess: Any) -> Callable[[dict[str, Any]], Solution]:
        return lambda options: self.problem.solve_least_penetration(x, u, t0_s, guess, options)

    def solve(self, x: np.ndarray, u: np.ndarray, t0_s: float, keep: bool = True,
              budget: Budget | None = None) -> Solution:
        """One solve from ``x``, ``u`` at ``t0_s``: the configured guess, then fallbacks.

        A guess that fails is a bad guess, not a missing plan: the next of
        :data:`FALLBACK_GUESSES` is tried while the ``budget`` lasts, on the
        least-penetration problem (``simulation.fallback: soft``, whose converged "no"
        is a definite answer with the plan of least penetration) or on the hard one.
        With ``shift`` and no plan to shift (the first cycle) the soft fallbacks come
        first: from the same reference they find the plans the hard problem finds, and
        where there is none their "no" gets the whole budget.
        The configured guess may use ``simulation.first_guess_share`` of the budget, the
        first fallback :data:`FIRST_FALLBACK_SHARE` of what is left, each later one an
        equal part of what is left. The returned solution's ``init`` lists every start
        tried, and its ``solve_s`` is their total. A feasible solution becomes the start
        of the next shift unless ``keep`` is false.
        """
        budget = budget or Budget("none", np.inf, 0)
        self._start_up(x, u, t0_s)
        first = self._first_guess(t0_s)
        configured = [("", self._hard(x, u, t0_s, first))]
        soft = self.settings.fallback == "soft"
        if soft:
            if self.init in ("shift", "shift-duals") and not isinstance(first, Shift):
                configured = []  # nothing to shift: the fallbacks start from the reference
            guesses = list(FALLBACK_GUESSES)
            fallbacks = [("soft ", self._soft(x, u, t0_s, g)) for g in guesses]
        else:
            guesses = [g for g in FALLBACK_GUESSES if g != first]
            fallbacks = [("", self._hard(x, u, t0_s, g)) for g in guesses]
        shares = [self.settings.first_guess_share] * len(configured) + [
            FIRST_FALLBACK_SHARE if n == 0 and len(fallbacks) > 1 else 1.0 / (len(fallbacks) - n)
            for n in range(len(fallbacks))]
        attempts: list[tuple[float, str, Callable[[dict[str, Any]], Solution]]] = [
            (share, prefix, attempt) for share, (prefix, attempt)
            in zip(shares, configured + fallbacks, strict=True)]
        if (self.second is not None and not self.second.background and configured
                and fallbacks and budget.mode == "wall"):  # not beside a start-up solve
            shift = self._shifted(t0_s)
            if (self.settings.second_guess_init == "shift" and shift is not None
                    and self.init != "shift"):
                # the plan in hand, shifted, with the configured guess's share; the
                # fallbacks follow as without the helper
                beside, share, prefix, rest = (shift, False), shares[0], "", attempts[1:]
            else:  # the first fallback, with its own share
                beside, share, prefix, rest = ((guesses[0], soft), shares[1],
                                               fallbacks[0][0], attempts[2:])
            race = Race(self, configured[0][1], (x, u, t0_s, *beside), share, prefix, budget)
            attempts = [(shares[0], "", race), *rest]
        sol = self._in_turn(attempts, budget)
        if keep and is_feasible(sol):
            self.latest = sol
        return sol

    def _start_up(self, x: np.ndarray, u: np.ndarray, t0_s: float) -> None:
        """``simulation.startup: helper``: collect the start-up solve's plan, or begin one.

        Begun at each cycle where the loop's shifts have not yet found a plan of their own
        (none to shift, or only the start-up's), from that cycle's state: from the
        start-up plan shifted once there is one, else from the scenario's ``init``. A
        feasible plan that comes back becomes :attr:`latest` unless a cycle has found one
        since; once one has, a start-up still running is stopped, so that the helper
        races second guesses again. Every start-up is logged in :attr:`startups`.
        """
        helper = self.second
        if (helper is None or self.settings.startup != "helper"
                or self.init not in ("shift", "shift-duals")):
            return
        own = self.latest is not None and self.latest is not self._startup_plan
        if helper.background:
            if helper.arrived():
                self._collect(helper, t0_s)
            elif own and not self._stopping:  # stopped now, read when back: the cycles
                helper.stop()  # have a plan of their own and may race again
                self._stopping = True
            if helper.background or self.second is None:
                return
        if own:
            return  # the cycles' own shifts have a plan
        source = self.problem.scenario.source
        try:
            guess = self._shifted(t0_s) or as_guess(self.problem.scenario.init, source)
            helper.begin(x, u, t0_s, guess)
        except (OSError, RuntimeError, InputError) as exc:
            self.second = None
            self.startups.append({"t0_s": t0_s, "outcome": f"not begun: {exc}"})
            return
        self.startups.append({"t0_s": t0_s, "init": guess.label})

    def _collect(self, helper: SecondGuess, t0_s: float) -> None:
        """Read the start-up's answer, which is there.

        Its plan becomes :attr:`latest` if no cycle has found one of its own since.
        """
        log = self.startups[-1] if self.startups else {}
        try:
            answer = helper.answer()
        except (OSError, RuntimeError) as exc:
            self.second = None
            log["outcome"] = f"no answer: {exc}"
            return
        log.update(back_s=t0_s, wall_s=answer.wall_s, outcome=answer.error or (
            "stopped: the cycles have a plan of their own" if self._stopping else "answered"))
        self._stopping = False
        sol = answer.solution
        if sol is None:
            return
        log.update(status=sol.status, iterations=sol.iterations)
        if is_feasible(sol) and (self.latest is None or self.latest is self._startup_plan):
            self.latest = self._startup_plan = sol
            log["used"] = True

    def end_start_up(self) -> None:
        """Stop a start-up still running and drop its answer (an episode's end)."""
        if self.second is not None and self.second.background:
            try:
                self.second.drain()
            except (OSError, RuntimeError):
                self.second = None
            if self.startups and "outcome" not in self.startups[-1]:
                self.startups[-1]["outcome"] = "stopped at the episode's end"
        self._stopping = False

    def probe(self, x: np.ndarray, u: np.ndarray, t0_s: float, budget: Budget) -> Solution:
        """Whether a plan exists from ``x``, ``u`` at ``t0_s``: the last-chance probe.

        ``trigger.probe: hard`` is :meth:`solve`. ``soft`` first gives the hard problem
        :data:`PROBE_HARD_ITERATIONS` from the plan in hand shifted one cycle on, whatever
        the ``init`` (a quick yes where that plan still works; the configured guess when
        there is none), then solves the least-penetration problem from each of
        :data:`FALLBACK_GUESSES` until one finds a plan; each converged "no" is a local
        minimum of penetration above :data:`~avoidopt.solution.SLACK_TOL`. Every solve
        stops at an equal share of what is left of the ``budget``. Returns the solution
        that found a plan, or the last one, as :meth:`_in_turn` does.
        """
        if self.settings.trigger.probe == "hard":
            return self.solve(x, u, t0_s, keep=False, budget=budget)
        hard = self._hard(x, u, t0_s, self._shifted(t0_s) or self._first_guess(t0_s))

        def shifted(options: dict[str, Any]) -> Solution:
            options["max_iter"] = min(options.get("max_iter", PROBE_HARD_ITERATIONS),
                                      PROBE_HARD_ITERATIONS)
            return hard(options)

        steps = [("", shifted)] + [("soft ", self._soft(x, u, t0_s, g))
                                   for g in FALLBACK_GUESSES]
        return self._in_turn([(1.0 / (len(steps) - n), prefix, attempt)
                              for n, (prefix, attempt) in enumerate(steps)], budget)

    def _in_turn(self, attempts: list[tuple[float, str, Callable[[dict[str, Any]], Solution]]],
                 budget: Budget) -> Solution:
        """Run ``attempts`` in turn until one finds a plan or the ``budget`` is spent.

        Each is (its share of what is left of the budget, a label prefix, the solve given
        Ipopt options). Returns the plan found, else the converged "no" of least
        penetration (the soft problem's), else the last solution. Its ``init`` lists every
        start tried (with ``; kept ...`` when the one returned is not the last), and its
        ``solve_s`` is their total: the cycle spent them all. ``budget.answered`` says
        whether the solution returned, if a plan or a converged "no", came before the
        deadline.
        """
        tried: list[str] = []
        spent = 0.0
        # the answer so far, ranked: before the deadline, a plan, least penetration
        best: tuple[tuple[bool, bool, float], Solution, str] | None = None
        for n, (share, prefix, attempt) in enumerate(attempts):
            start, cpu = time.perf_counter(), time.process_time()
            sol = attempt(budget.options(share))
            wall_s = time.perf_counter() - start
            cpu_s = time.process_time() - cpu
            if isinstance(attempt, Race):  # it timed its own solve; the helper's CPU too
                cpu_s += attempt.helper_cpu_s
            else:
                self.reserve.note(wall_s, sol)
            budget.charge(wall_s, sol, cpu_s)
            spent += sol.timings["solve_s"]
            label = prefix + sol.init
            if is_answer(sol):
                rank = (budget.late, not is_feasible(sol), depth(sol))
                if best is None or rank < best[0]:
                    best = (rank, sol, label)
            if is_feasible(sol) or budget.exhausted or n == len(attempts) - 1:
                break
            tried.append(f"{label} ({sol.status}, {sol.iterations} it)")
        budget.answered = best is not None and not best[0][0]
        if best is not None and best[1] is not sol:
            label = f"{label} ({sol.status}, {sol.iterations} it); kept {best[2]}"
            sol = best[1]
        sol.init = ", then ".join([*tried, label])
        sol.timings["solve_s"] = spent
        return sol

    def _ready_at(self, x: np.ndarray, u: np.ndarray, t0_s: float) -> Solution | None:
        """The plan the last cycle's probe found, if it starts from ``x``, ``u`` at ``t0_s``.

        The probe solved this cycle's problem one cycle early, from the state it
        predicted; that plan was ready before its deadline. It starts here when the pilot
        held the input and nothing unmodelled moved the aircraft.
        """
        sol = self.ready
        if (sol is None or abs(sol.t0_s - t0_s) > 1e-6 or not np.array_equal(sol.u0, u)
                or np.any(np.abs(sol.x0 - x) > READY_STATE_TOL)):
            return None
        return sol
