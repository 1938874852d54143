"""The outer loop: solve every cycle while the pilot flies, trigger, fly the plan.

The loop follows the paper's Sections II.D and III.B. At each cycle start ``t`` the pilot
sets an input, held until the next cycle; the solve of that cycle starts from the state
predicted ``t_d`` ahead (``s = t + t_d``) so that its plan is ready when it is needed.
The threat test flies the reference (the pilot's input held) from that state for one
horizon. The trigger fires at ``s`` when there is a threat and either the reference
enters a PV within a threshold (``time_to_entry``) or the solve from the state one cycle
further on finds no plan (``last_chance``: the last moment an avoidance plan is known to
exist). That probe (:meth:`Simulator.probe`) asks the hard problem briefly, then the
least-penetration problem, whose "no" comes in tens of iterations where the hard
problem's seldom comes before the deadline. The cycle's own solve falls back on the same
least-penetration problem (:meth:`Simulator.solve`): when it answers "no" under a threat
the trigger fires at once and the override flies the plan of least penetration; when it
is late, or says "no", the plan the previous cycle's probe found from this very state is
flown instead, if there is one. With ``simulation.second_guess: process`` a second guess
is solved in a helper process beside the configured one (:class:`Race`,
:mod:`avoidopt.control.second`): the latest plan shifted where the configured guess is
another one (``second_guess_init: shift``), else the first fallback.
After the trigger the aircraft flies the plan (perfect tracking of its nodes; between
nodes the true equations of motion under the plan's inputs) to its end, then the pilot
has control again. Solves carry on every cycle after the trigger; a failed one never
replaces the plan being flown, and the first plan found replaces one flown without a
plan (the least penetration).
"""

from __future__ import annotations

import contextlib
import gc
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avoidopt.aircraft.simulate import flight_path, fly
from avoidopt.control.pilot import make_pilot
from avoidopt.control.second import STOP_LOOP, SecondGuess, racing
from avoidopt.control.second import shared as shared_second_guess
from avoidopt.control.tracking import FeedbackTracker
from avoidopt.guess import Reference, Shift, Turn
from avoidopt.nlp import Termination
from avoidopt.problem import AvoidanceProblem
from avoidopt.records.guess import as_guess
from avoidopt.scenario.schema import Simulation
from avoidopt.shapes import CanonicalPV
from avoidopt.solution import Solution

_EPS_S = 1e-9


@contextlib.contextmanager
def settled_heap() -> Iterator[None]:
    """Keep what exists now out of the cyclic garbage collector's full passes.

    A full (generation 2) collection walks every tracked object: with the Pyomo models
    of a trap episode that took 40-70 ms and landed inside a cycle's solves at random.
    Collected once here and frozen (:func:`gc.freeze`), the models are skipped; what
    the episode allocates is collected as usual. Unfrozen at the end. Does nothing when
    the caller has frozen objects already (theirs are not ours to unfreeze).
    """
    if gc.get_freeze_count():
        yield
        return
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def is_feasible(sol: Solution | None) -> bool:
    """Whether a solve produced a plan that can be flown."""
    return sol is not None and sol.is_feasible


def is_answer(sol: Solution) -> bool:
    """Whether a solve ended with a definite answer.

    A plan, the soft problem's converged least penetration, or Ipopt's converged local
    infeasibility of the hard problem.
    """
    return sol.termination.converged or sol.termination == Termination.INFEASIBLE


def _depth(sol: Solution) -> float:
    """How far an answer is from a plan (0: a plan).

    The soft problem's least penetration (gauge); infinite for the hard problem's local
    infeasibility.
    """
    if sol.slack:
        return float(sol.safety.largest_slack)
    return 0.0 if is_feasible(sol) else np.inf


@dataclass
class Plan:
    """An avoidance plan on the scene's clock.

    Attributes:
        sol: The solve it comes from.
        nodes: Node states (N + 1, 6) flown: the solution's nodes when it is feasible
            (perfect tracking), else its inputs replayed on the true dynamics from its
            initial state.
    """

    sol: Solution
    nodes: np.ndarray

    @property
    def start_s(self) -> float:
        """Time of node 0 (s)."""
        return self.sol.t0_s

    @property
    def end_s(self) -> float:
        """Time of node N (s)."""
        return self.sol.t0_s + float(self.sol.t_s[-1])

    def node_before(self, t_s: float) -> int:
        """Index of the interval that holds ``t_s``."""
        dt = float(self.sol.t_s[1] - self.sol.t_s[0])
        return int(np.clip(np.floor((t_s - self.start_s) / dt + 1e-9), 0, len(self.sol.u) - 1))

    def input_at(self, t_s: float) -> np.ndarray:
        """Input (3,) flown at ``t_s``; the terminal input after the end."""
        if t_s >= self.end_s - _EPS_S:
            return self.sol.u_f.copy()
        return self.sol.u[self.node_before(t_s)].copy()


def make_plan(sol: Solution, ac) -> Plan:
    """The plan flown from a solve (see :class:`Plan`)."""
    if is_feasible(sol):
        return Plan(sol, sol.x.copy())
    nodes = [sol.x[0]]
    for k, u in enumerate(sol.u):
        dt = float(sol.t_s[k + 1] - sol.t_s[k])
        nodes.append(fly(ac, nodes[-1], u, dt)[1][-1])
    return Plan(sol, np.array(nodes))


@dataclass
class Flown:
    """The path actually flown, sampled.

    Times (s), states (., 6), inputs (., 3), mode (``pilot`` or ``override``) and the
    distance (m) to the plan's path while the override flies (0 under perfect tracking,
    NaN while the pilot flies).
    """

    t: list[float] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    u: list[np.ndarray] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    tracking_error_m: list[float] = field(default_factory=list)

    def add(self, t: np.ndarray, x: np.ndarray, u: np.ndarray, mode: str,
            error_m: np.ndarray | None = None) -> None:
        """Append samples (``u``: one input, or one per sample).

        A first sample at the time of the last one recorded is skipped.
        """
        u = np.broadcast_to(np.asarray(u, float), (len(t), 3))
        err = np.full(len(t), np.nan) if error_m is None else np.asarray(error_m, float)
        for ti, xi, ui, ei in zip(t, x, u, err, strict=True):
            if self.t and ti <= self.t[-1] + _EPS_S:
                continue
            self.t.append(float(ti))
            self.x.append(np.asarray(xi, float))
            self.u.append(np.array(ui))
            self.mode.append(mode)
            self.tracking_error_m.append(float(ei))


@dataclass
class Cycle:
    """One solve of the loop (times in s on the scene's clock)."""

    t: float
    plan_t0_s: float
    phase: str
    status: str
    iterations: int
    solve_s: float
    init: str
    time_to_entry_s: float | None = None
    threat_pv: str | None = None
    probe: dict[str, Any] | None = None
    action: str = ""
    message: str = ""
    """Ipopt's message when the solve did not give a feasible plan."""
    wall_s: float = 0.0
    """Wall time (s) of the cycle's solve, set-up and retry included."""
    cpu_s: float = 0.0
    """CPU time (s) the process had in that wall time, all its threads together, and the
    second-guess helper's where the loop waited for it: well below ``wall_s``, the
    machine gave the processor to something else (the cycle's lateness is then not the
    solve's). A Dask worker running several tasks at once in threads over-counts it."""
    late: bool = False
    """The cycle's solve had no answer (a plan, or a converged "no") before its deadline:
    nothing it found is flown."""
    adopted: bool = False
    """Its plan became the plan flown."""

    def to_record(self) -> dict[str, Any]:
        """JSON form."""
        return dict(self.__dict__)


@dataclass
class Episode:
    """A simulated episode: what was flown, every solve, the triggers."""

    problem: AvoidanceProblem
    settings: Simulation
    init: str
    flown: Flown
    cycles: list[Cycle]
    triggers: list[dict[str, Any]]
    plans: list[Plan]
    wall_s: float
    second_guess: str = "none"
    """``process`` if a helper raced a second guess from the start, else ``none``."""
    second_guess_why: str = ""
    """Why (``simulation.second_guess``, or what :func:`~avoidopt.control.second.racing`
    found for ``auto``)."""

    @property
    def trigger_time_s(self) -> float | None:
        """Time of the first trigger (s), or None."""
        return self.triggers[0]["t_s"] if self.triggers else None


def _samples(t0: float, t1: float, step: float) -> np.ndarray:
    """Times from ``t0`` to ``t1`` inclusive, ``step`` apart (the last one may be closer)."""
    n = max(1, int(np.ceil((t1 - t0) / step - 1e-9)))
    return np.minimum(t0 + step * np.arange(n + 1), t1)


def _reachable(pvs: tuple[CanonicalPV, ...], p0: np.ndarray, reach_m: float,
               horizon_s: float) -> list[CanonicalPV]:
    """PVs whose bounding ball comes within ``reach_m`` of ``p0`` during the horizon."""
    return [pv for pv in pvs
            if np.linalg.norm(pv.center - p0) - pv.radius_m
            - np.linalg.norm(pv.velocity) * horizon_s <= reach_m]


RESERVE_WINDOW = 20
"""Solves over which :meth:`Simulator.reserve_s` takes its largest figures."""
RESERVE_DEFAULT_S = (0.02, 0.01)
"""Time outside Ipopt and time of one iteration (s) assumed before any solve was timed."""
RESERVE_MAX_SHARE = 0.1
"""Largest share of the deadline the reserve takes. A solve that rebuilt its model (a
culled PV came within reach) spent seconds outside Ipopt once; uncapped, the next
:data:`RESERVE_WINDOW` solves would have no time at all."""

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
    may end after the limit (:meth:`Simulator.reserve_s`)."""
    spent_s: float = 0.0
    spent_cpu_s: float = 0.0
    spent_iterations: int = 0
    answered: bool = False
    """The latest run of solves had its answer, a plan or a converged "no", before the
    deadline (:meth:`Simulator._in_turn`)."""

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


class Simulator:
    """Runs the outer loop on a compiled problem; see the module docstring.

    Args:
        problem: The compiled problem (its scenario gives the initial state and PVs).
        settings: Episode settings (default: the scenario's ``simulation``).
        init: Initial guess of each solve (default: the settings' ``init``).
        progress: Called with the simulated time (s) after each cycle.
        episodes_at_once: Episodes flown at once on this machine (a campaign's workers),
            for ``second_guess: auto`` (:func:`avoidopt.control.second.racing`).
    """

    def __init__(self, problem: AvoidanceProblem, settings: Simulation | None = None,
                 init: str | None = None, progress: Callable[[float], None] | None = None,
                 episodes_at_once: int = 1):
        self.problem = problem
        self.settings = settings or problem.scenario.simulation
        self.init = init or self.settings.init
        self.progress = progress
        self.data = problem.scene
        self.ac = self.data.aircraft
        self.tf_s = self.data.N * self.data.dt_s
        self.pilot = make_pilot(self.settings.pilot, self.data, self.data.pvs)
        self.track = self.settings.tracking
        self.tracker = (FeedbackTracker(self.track, self.data)
                        if self.track.mode == "feedback" else None)
        self.latest: Solution | None = None  # newest feasible solve, for shift starts
        # the latest solves' time outside Ipopt and time per iteration (s)
        self._outside_s: deque[float] = deque(maxlen=RESERVE_WINDOW)
        self._iteration_s: deque[float] = deque(maxlen=RESERVE_WINDOW)
        self.ready: Solution | None = None  # the plan the last cycle's probe found in time
        # compiled now, not inside the first deadlines
        problem.wait_for_library()
        st = self.settings
        if st.fallback == "soft" or (st.trigger.mode == "last_chance"
                                     and st.trigger.probe == "soft"):
            problem.soft_twin.wait_for_library()
        # the helper of simulation.second_guess; not for a model the user extended (the
        # helper's copy would not have the extension)
        self.second: SecondGuess | None = None
        problem.sync()
        race, self.second_guess_why = racing(st, episodes_at_once)
        if race and problem.watch.extensions:
            race, self.second_guess_why = False, "the model has extensions the helper lacks"
        if race:
            try:
                self.second = shared_second_guess()
                self.second.load(problem.scenario, problem.scenario_hash)
            except (OSError, RuntimeError) as exc:
                self.second = None
                self.second_guess_why = f"no helper process ({exc})"
                warnings.warn(f"second_guess: {st.second_guess}: no helper process ({exc}); "
                              "the fallbacks run after the configured guess", stacklevel=2)
        self.second_guess = "process" if self.second is not None else "none"
        """How the episode starts: ``process`` (a helper races a second guess) or ``none``;
        ``second_guess_why`` says why."""

    # --- pieces -------------------------------------------------------------------

    def time_to_entry(self, x: np.ndarray, u: np.ndarray,
                      t0_s: float) -> tuple[float, str] | None:
        """Time (s) until the reference from ``x`` (input ``u`` held) enters a PV, and its name.

        None when it stays outside every PV for one horizon.
        """
        t_rel = _samples(0.0, self.tf_s, min(self.settings.sample_s, 0.1))
        _, path = fly(self.ac, x, u, self.tf_s, t_rel)
        reach = float(np.max(np.linalg.norm(path[:, :3] - x[:3], axis=1)))
        first = None
        scene = tuple(pv.at(t0_s) for pv in self.data.pvs)
        for pv in _reachable(scene, x[:3], reach, self.tf_s):
            g = pv.gauge(path[:, :3], t_rel)
            inside = np.nonzero(g < 1.0)[0]
            if inside.size == 0:
                continue
            k = int(inside[0])
            if k == 0:
                t_in = 0.0
            else:  # linear in the gauge between the samples either side of the entry
                a = (g[k - 1] - 1.0) / (g[k - 1] - g[k])
                t_in = float(t_rel[k - 1] + a * (t_rel[k] - t_rel[k - 1]))
            if first is None or t_in < first[0]:
                first = (t_in, pv.name)
        return first

    def budget(self) -> Budget:
        """A fresh budget for one cycle's solves (``simulation.deadline*``)."""
        st = self.settings
        return Budget(st.deadline, st.deadline_time_s, st.deadline_iterations,
                      reserve_s=self.reserve_s() if st.deadline == "wall" else 0.0)

    def reserve_s(self) -> float:
        """What a solve needs (s) beside Ipopt's limit.

        The largest time outside Ipopt plus the largest time per iteration over the last
        :data:`RESERVE_WINDOW` solves, at most :data:`RESERVE_MAX_SHARE` of the deadline.
        """
        outside = max(self._outside_s, default=RESERVE_DEFAULT_S[0])
        iteration = max(self._iteration_s, default=RESERVE_DEFAULT_S[1])
        return min(outside + iteration, RESERVE_MAX_SHARE * self.settings.deadline_time_s)

    def _timed(self, wall_s: float, sol: Solution) -> None:
        """Note a solve's wall time beside Ipopt's for :meth:`reserve_s`."""
        ipopt_s = sol.timings["solve_s"]
        self._outside_s.append(max(wall_s - ipopt_s, 0.0))
        if sol.iterations > 0:
            self._iteration_s.append(ipopt_s / sol.iterations)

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
        if self.second is not None and configured and fallbacks and budget.mode == "wall":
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
                self._timed(wall_s, sol)
            budget.charge(wall_s, sol, cpu_s)
            spent += sol.timings["solve_s"]
            label = prefix + sol.init
            if is_answer(sol):
                rank = (budget.late, not is_feasible(sol), _depth(sol))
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

    def _limit(self, u: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The pilot's command within the input bounds and the rate limits over a cycle."""
        step = self.data.u_rate * self.settings.cycle_s
        u = np.clip(u, u_prev - step, u_prev + step)
        return np.clip(u, self.data.u_lb, self.data.u_ub)

    def _truth(self, x: np.ndarray, u, duration_s: float, t_eval: np.ndarray):
        """The true aircraft (with the tracking settings' wind and thrust mismatch)."""
        return fly(self.ac, x, u, duration_s, t_eval, self.track.wind_mps,
                   self.track.thrust_factor)[1]

    def _fly_pilot(self, x: np.ndarray, u: np.ndarray, t0: float, t1: float) -> np.ndarray:
        t = _samples(t0, t1, self.settings.sample_s)
        xs = self._truth(x, u, t1 - t0, t - t0)
        self.flown.add(t, xs, u, "pilot")
        return xs[-1]

    def _fly_plan(self, plan: Plan, t0: float, t1: float, x: np.ndarray) -> np.ndarray:
        """Fly ``plan`` over [t0, t1] from the true state ``x``; returns the state at t1.

        Perfect tracking: from each node the model's dynamics under its input (``x`` is
        then on the plan). Feedback: the true aircraft under the tracker, against the
        plan's continuous path.
        """
        dt = float(plan.sol.t_s[1] - plan.sol.t_s[0])
        t = t0
        while t < t1 - _EPS_S:
            k = plan.node_before(t)
            tk = plan.start_s + k * dt
            seg_end = min(t1, tk + dt)
            ts = _samples(t, seg_end, self.settings.sample_s)
            u_k = plan.sol.u[k]
            if self.tracker is None:
                xs = fly(self.ac, plan.nodes[k], u_k, seg_end - tk, ts - tk)[1]
                self.flown.add(ts, xs, u_k, "override", np.zeros(len(ts)))
            else:
                ref = flight_path(self.ac, plan.nodes[k], u_k, dt)
                off = t - tk
                self.tracker.accumulate(ref(off), x, seg_end - t)

                def law(tau, xx, ref=ref, off=off, u_k=u_k):
                    return self.tracker.input(ref(off + tau), u_k, xx, self.track.wind_mps)

                xs = self._truth(x, law, seg_end - t, ts - t)
                xr = ref(ts - tk).T
                us = [law(tau, xx) for tau, xx in zip(ts - t, xs, strict=True)]
                self.flown.add(ts, xs, us, "override",
                               np.linalg.norm(xs[:, :3] - xr[:, :3], axis=1))
            x = xs[-1]
            t = seg_end
        return x

    def state_on(self, plan: Plan, t_s: float) -> np.ndarray:
        """The state at ``t_s`` of an aircraft flying ``plan``."""
        if t_s >= plan.end_s - _EPS_S:
            return plan.nodes[-1].copy()
        k = plan.node_before(t_s)
        tk = plan.start_s + k * float(plan.sol.t_s[1] - plan.sol.t_s[0])
        return fly(self.ac, plan.nodes[k], plan.sol.u[k], t_s - tk)[1][-1]

    # --- the loop -------------------------------------------------------------------

    def run(self) -> Episode:
        """Simulate ``settings.duration_s`` seconds."""
        # no user code runs until the episode ends: the model is checked once, not per solve
        with settled_heap(), self.problem.exclusive():
            return self._run()

    def _run(self) -> Episode:
        st = self.settings
        wall = time.perf_counter()
        self.flown = Flown()
        cycles: list[Cycle] = []
        triggers: list[dict[str, Any]] = []
        plans: list[Plan] = []
        t, x, u_prev = 0.0, self.data.x0.copy(), self.data.u0.copy()
        plan: Plan | None = None
        t_d = st.t_d_s
        while t < st.duration_s - _EPS_S:
            s = t + t_d
            if self.second is not None:
                # a helper stopped last cycle finishes in what is left of that cycle in
                # real time; simulated, the next cycle follows at once
                try:
                    self.second.drain()
                except (OSError, RuntimeError):
                    self.second = None  # the fallbacks run in turn from now on
            if plan is None:  # the pilot flies
                u = self._limit(self.pilot.command(t, x, u_prev), u_prev)
                x_s = fly(self.ac, x, u, t_d)[1][-1]
                threat = self.time_to_entry(x_s, u, s)
                tte = None if threat is None else threat[0]
                budget = self.budget()
                sol = self.solve(x_s, u, s, budget=budget)
                late = not budget.answered
                ready, self.ready = self._ready_at(x_s, u, s), None
                cyc = Cycle(t, s, "pilot", sol.status, sol.iterations, sol.timings["solve_s"],
                            sol.init, tte, None if threat is None else threat[1],
                            wall_s=budget.spent_s, cpu_s=budget.spent_cpu_s, late=late)
                fire = False
                if tte is not None:
                    if st.trigger.mode == "time_to_entry":
                        fire = tte <= st.trigger.time_to_entry_s
                    elif not late and not is_feasible(sol):  # a "no" now: nothing to wait for
                        cyc.probe = {"t0_s": s + st.cycle_s, "status": "not run",
                                     "late": False, "why": "no plan from this cycle's state"}
                        fire = True
                    elif budget.exhausted:  # no time to confirm a plan one cycle on
                        cyc.probe = {"t0_s": s + st.cycle_s, "status": "not run",
                                     "late": True}
                        fire = True
                    else:
                        x_p = fly(self.ac, x_s, u, st.cycle_s)[1][-1]
                        spent, cpu = budget.spent_s, budget.spent_cpu_s
                        probe = self.probe(x_p, u, s + st.cycle_s, budget)
                        cyc.probe = {"t0_s": s + st.cycle_s, "kind": st.trigger.probe,
                                     "status": probe.status, "iterations": probe.iterations,
                                     "solve_s": probe.timings["solve_s"], "init": probe.init,
                                     "wall_s": budget.spent_s - spent,
                                     "cpu_s": budget.spent_cpu_s - cpu, "late": not budget.answered}
                        if probe.slack:  # the soft problem's least penetration (gauge)
                            cyc.probe["penetration"] = probe.safety.largest_slack
                        # a late probe is no signal either way: with no plan known to
                        # exist one cycle on, the plan in hand is taken now
                        fire = not budget.answered or not is_feasible(probe)
                        if not fire:  # ready for the next cycle, if its state is this one
                            self.ready = probe
                cyc.message = "" if is_feasible(sol) else sol.message
                cycles.append(cyc)
                enforced = late and st.deadline != "none"
                flown = sol
                if fire and (enforced or not is_feasible(sol)) and ready is not None:
                    flown = ready
                elif fire and enforced:
                    cyc.action = "trigger due, plan late: the pilot flies on"
                    fire = False
                if fire and s < st.duration_s - _EPS_S:
                    x = self._fly_pilot(x, u, t, s)
                    plan = make_plan(flown, self.ac)
                    plans.append(plan)
                    cyc.adopted = True
                    if self.tracker is not None:
                        self.tracker.reset()
                    triggers.append({"t_s": s, "plan_status": flown.status,
                                     "plan_from": "solve" if flown is sol else "probe",
                                     "time_to_entry_s": tte, "threat_pv": cyc.threat_pv,
                                     "mode": st.trigger.mode})
                    cyc.action = ("trigger" if flown is sol and is_feasible(sol)
                                  else "trigger without a plan" if flown is sol
                                  else "trigger: the plan the last cycle's probe found")
                    t = s
                else:
                    t1 = min(t + st.cycle_s, st.duration_s)
                    x = self._fly_pilot(x, u, t, t1)
                    t = t1
                u_prev = u
            else:  # the override flies the plan
                t1 = min(t + st.cycle_s, plan.end_s, st.duration_s)
                if s < plan.end_s - _EPS_S:
                    budget = self.budget()
                    sol = self.solve(self.state_on(plan, s), plan.input_at(s), s, budget=budget)
                    late = not budget.answered
                    cyc = Cycle(t, s, "override", sol.status, sol.iterations,
                                sol.timings["solve_s"], sol.init, wall_s=budget.spent_s,
                                cpu_s=budget.spent_cpu_s, late=late)
                    if not is_feasible(sol):
                        cyc.action = "failed: kept the plan flown"
                        cyc.message = sol.message
                    elif late and st.deadline != "none":
                        cyc.action = "late: kept the plan flown"
                    elif (st.replan or not is_feasible(plan.sol)) and s <= t1 + _EPS_S:
                        # the new plan starts at s; a plan replaces a least penetration
                        cyc.action = "adopted" if st.replan else "adopted: a plan at last"
                        x = self._fly_plan(plan, t, s, x)
                        t = s
                        plan = make_plan(sol, self.ac)
                        plans.append(plan)
                        cyc.adopted = True
                        t1 = min(t1, plan.end_s)
                    cycles.append(cyc)
                x = self._fly_plan(plan, t, t1, x)
                t = t1
                if t >= plan.end_s - _EPS_S:
                    u_prev = plan.sol.u_f.copy()
                    plan = None
                    if cycles:
                        cycles[-1].action = (cycles[-1].action + "; " if cycles[-1].action
                                             else "") + "override ends"
            if self.progress is not None:
                self.progress(min(t, st.duration_s))
        return Episode(self.problem, st, self.init, self.flown, cycles, triggers, plans,
                       time.perf_counter() - wall, self.second_guess, self.second_guess_why)


class Race:
    """The configured guess in this process and a second guess in the helper, at once.

    The second guess (``fallback``: state, input, time, guess, whether on the soft problem)
    is the latest plan shifted or the first fallback (:meth:`Simulator.solve`). Called
    like any attempt of :meth:`Simulator._in_turn`, with the configured guess's options;
    the second guess gets ``share`` of the budget as it stands at the start. The
    first to find a plan stops the other (``simulation.second_guess: process``). Returns
    the plan found, else the better answer of the two (:func:`_depth`), else the
    configured guess's solution. Its ``init`` names both; where the helper's answer is
    returned, its ``solve_s`` is the wall time from the start until that answer was here.

    Attributes:
        helper_cpu_s: The helper's CPU time in the last call (s), where it was waited for.
    """

    def __init__(self, sim: Simulator, configured: Callable[[dict[str, Any]], Solution],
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
        sim._timed(time.perf_counter() - start, sol)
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
        other = solved.adopt(answer.result, answer.label, answer.key, x, u, t0_s)
        if other is None:
            sol.init = f"{theirs} (another NLP: not used) beside {sol.init}"
            return sol
        other.timings["solve_s"] = time.perf_counter() - start
        if _rank(other) <= _rank(sol):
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
        self.sim._timed(time.perf_counter() - start, sol)
        sol.init = note + sol.init
        return sol


def _rank(sol: Solution) -> tuple[bool, float]:
    """Orders the outcomes of one cycle's solves: answers first, then by :func:`_depth`."""
    return (False, _depth(sol)) if is_answer(sol) else (True, np.inf)


def simulate(problem: AvoidanceProblem, settings: Simulation | None = None,
             init: str | None = None, progress: Callable[[float], None] | None = None,
             episodes_at_once: int = 1) -> Episode:
    """Run one receding-horizon episode (see :class:`Simulator`)."""
    return Simulator(problem, settings, init, progress, episodes_at_once).run()
