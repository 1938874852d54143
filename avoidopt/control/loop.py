"""The outer loop: solve every cycle while the pilot flies, trigger, fly the plan.

The loop follows the paper's Sections II.D and III.B. At each cycle start ``t`` the pilot
sets an input, held until the next cycle; the solve of that cycle starts from the state
predicted ``t_d`` ahead (``s = t + t_d``) so that its plan is ready when it is needed.
The threat test flies the reference (the pilot's input held) from that state for one
horizon. The trigger fires at ``s`` when there is a threat and either the reference
enters a PV within a threshold (``time_to_entry``) or the solve from the state one cycle
further on finds no plan (``last_chance``: the last moment an avoidance plan is known to
exist). That probe (:meth:`CycleSolver.probe`) asks the hard problem briefly, then the
least-penetration problem, whose "no" comes in tens of iterations where the hard
problem's seldom comes before the deadline. The cycle's own solve falls back on the same
least-penetration problem (:meth:`CycleSolver.solve`): when it answers "no" under a threat
the trigger fires at once and the override flies the plan of least penetration; when it
is late, or says "no", the plan the previous cycle's probe found from this very state is
flown instead, if there is one. With ``simulation.second_guess: process`` a second guess
is solved in a helper process beside the configured one (:class:`~avoidopt.control.race.Race`,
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
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from avoidopt.aircraft.simulate import fly
from avoidopt.control.backstop import (
    Backstop,
    EscapeSolution,
    Library,
    plan_clearance,
    scene_clearance,
)
from avoidopt.control.budget import Budget
from avoidopt.control.episode import Cycle, Episode, flown_clearance
from avoidopt.control.flight import Flight
from avoidopt.control.pilot import make_pilot
from avoidopt.control.plan import EPS_S, Flown, Plan, is_feasible, make_plan
from avoidopt.control.second import racing
from avoidopt.control.second import shared as shared_second_guess
from avoidopt.control.solves import CycleSolver
from avoidopt.errors import Problem as InputProblem
from avoidopt.errors import ScenarioError
from avoidopt.problem import AvoidanceProblem
from avoidopt.scenario.simulation import Simulation
from avoidopt.solution import Solution

NLP_TOL_M = 0.05
"""An NLP plan passes the backstop's check when its nodes, chords and terminal ray keep
the clearance asked less this (m): Ipopt's constraint tolerance, in metres."""


def _message(sol: Solution) -> str:
    """What a solve that gave no plan says: Ipopt's message, never "Unknown status"."""
    msg = sol.message or ""
    if not msg or "unknown status" in msg.lower():
        return f"{sol.status} after {sol.iterations} iterations"
    return msg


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


class Simulator(CycleSolver):
    """Runs the outer loop on a compiled problem; see the module docstring.

    Each cycle is a short run of named steps: the pilot flies (:meth:`_pilot_cycle`:
    sense the threat, solve, probe, decide, then trigger or fly on) or the override flies
    the plan (:meth:`_override_cycle`: solve, adopt or keep, fly).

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
        super().__init__(problem, settings or problem.scenario.simulation, init)
        self._check_terrain(problem.scenario)
        self.progress = progress
        self.data = problem.scene
        self.ac = self.data.aircraft
        self.pilot = make_pilot(self.settings.pilot, self.data, self.data.pvs)
        self.clearance = scene_clearance(problem)
        self.flight = Flight(self.data, self.settings, self.clearance)
        self.backstop = (Backstop(self.data, self.clearance)
                         if self.settings.backstop else None)
        if self.backstop is not None:  # the escape guess flies the same library
            problem._backstop = (problem.scene.pvs, self.backstop)
        # compiled now, not inside the first deadlines
        problem.wait_for_library()
        st = self.settings
        if st.fallback == "soft" or (st.trigger.mode == "last_chance"
                                     and st.trigger.probe == "soft"):
            problem.soft_twin.wait_for_library()
        # the helper of simulation.second_guess; not for a model the user extended (the
        # helper's copy would not have the extension)
        problem.sync()
        race, self.second_guess_why = racing(st, episodes_at_once)
        if race and problem.watch.extensions:
            race, self.second_guess_why = False, "the model has extensions the helper lacks"
        if race:
            try:
                self.second = shared_second_guess()
                self.second.load(problem.scenario, f"{problem.scenario_hash}/{problem.scene_key}",
                                 tuple(problem.edited.values()))
            except (OSError, RuntimeError) as exc:
                self.second = None
                self.second_guess_why = f"no helper process ({exc})"
                warnings.warn(f"second_guess: {st.second_guess}: no helper process ({exc}); "
                              "the fallbacks run after the configured guess", stacklevel=2)
        self.second_guess = "process" if self.second is not None else "none"
        """How the episode starts: ``process`` (a helper races a second guess) or ``none``;
        ``second_guess_why`` says why."""

    def _check_terrain(self, sc: Any) -> None:
        """Refuse an episode that flies past its terrain's cells (one line naming the key).

        Past them the ground stands only as the coarse tiles, and past the raster's edge
        (checked for the cells' reach) as nothing.
        """
        covered_s, need_s = sc.terrain_flight_s, self.tf_s + self.settings.duration_s
        if covered_s >= need_s - 1e-9:
            return
        if sc.terrain.reach_m is not None:
            key, fix = "terrain.reach_m", "raise it"
        else:
            key = "simulation.duration_s"
            fix = (f"load the scenario with avoidopt.scenario.for_episode(scenario, "
                   f"duration_s={self.settings.duration_s:g}), or give the file a "
                   "simulation section")
        raise ScenarioError([InputProblem(
            sc.source, key, f"the terrain's cells cover {covered_s:g} s of flight, the "
            f"episode and its last horizon need {need_s:g} s: {fix}")])

    def run(self) -> Episode:
        """Simulate ``settings.duration_s`` seconds."""
        # no user code runs until the episode ends: the model is checked once, not per solve
        self.end_start_up()  # another episode's, if the helper still runs one
        with settled_heap(), self.problem.exclusive():
            try:
                return self._run()
            finally:
                self.end_start_up()

    def _run(self) -> Episode:
        st = self.settings
        wall = time.perf_counter()
        self.flight.flown = Flown()
        self.cycles: list[Cycle] = []
        self.triggers: list[dict[str, Any]] = []
        self.plans: list[Plan] = []
        self.t, self.x, self.u_prev = 0.0, self.data.x0.copy(), self.data.u0.copy()
        self.plan: Plan | None = None
        while self.t < st.duration_s - EPS_S:
            self._drain_helper()
            if self.plan is None:
                self._pilot_cycle()
            else:
                self._override_cycle()
            if self.progress is not None:
                self.progress(min(self.t, st.duration_s))
        return Episode(self.problem, st, self.init, self.flight.flown, self.cycles,
                       self.triggers, self.plans, time.perf_counter() - wall,
                       self.second_guess, self.second_guess_why,
                       flown_clearance(self.clearance, self.flight.flown,
                                       self.data.margin_m), self.startups,
                       self.problem.scene.pvs)

    def _drain_helper(self) -> None:
        """Let a helper stopped last cycle finish.

        It would in what is left of that cycle in real time; simulated, the next cycle
        follows at once.
        """
        if self.second is not None and not self.second.background:  # start-up runs on
            try:
                self.second.drain()
            except (OSError, RuntimeError):
                self.second = None  # the fallbacks run in turn from now on

    def _pilot_cycle(self) -> None:
        """The pilot flies: sense, solve, probe, decide; then trigger or fly on one cycle."""
        st, t, x, u_prev = self.settings, self.t, self.x, self.u_prev
        s = t + st.t_d_s
        u = self.flight.limit(self.pilot.command(t, x, u_prev), u_prev)
        x_s = fly(self.ac, x, u, st.t_d_s)[1][-1]
        threat = self.flight.time_to_entry(x_s, u, s)  # sense
        tte = None if threat is None else threat[0]
        budget = self.budget()
        sol = self.solve(x_s, u, s, budget=budget)  # solve
        late = not budget.answered
        ready, self.ready = self._ready_at(x_s, u, s), None
        cyc = Cycle(t, s, "pilot", sol.status, sol.iterations, sol.timings["solve_s"],
                    sol.init, tte, None if threat is None else threat[1],
                    wall_s=budget.spent_s, cpu_s=budget.spent_cpu_s, late=late)
        x_p = fly(self.ac, x_s, u, st.cycle_s)[1][-1]  # the state one cycle on
        fire = tte is not None and self._fires(cyc, tte, sol, late, budget, x_p, u, s)  # probe
        escapes = self._escapes(cyc, x_s, x_p, u, s)  # the backstop, from s and one cycle on
        # the backstop's last chance: no escape clears one cycle on, and no NLP plan is
        # known to be ready then (the probe's)
        if (tte is not None and escapes is not None and not escapes[1].any_clears
                and self.ready is None):
            if not fire:
                cyc.backstop["why"] = "last chance: no escape clears one cycle on"
            fire = True
        cyc.message = "" if is_feasible(sol) else _message(sol)
        self.cycles.append(cyc)
        flown, fire = self._decide(cyc, sol, ready, late, fire, escapes)  # decide
        if fire and s < st.duration_s - EPS_S:  # fly: the override from s
            self.x = self.flight.fly_pilot(x, u, t, s)
            self._trigger(cyc, flown, sol, tte, s)
            self.t = s
        else:  # fly: the pilot on
            t1 = min(t + st.cycle_s, st.duration_s)
            self.x = self.flight.fly_pilot(x, u, t, t1)
            self.t = t1
        self.u_prev = u

    def _escapes(self, cyc: Cycle, x_s: np.ndarray, x_p: np.ndarray, u: np.ndarray,
                 s: float) -> tuple[Library, Library] | None:
        """The backstop's library from the plan's start ``x_s`` (at ``s``) and from ``x_p``."""
        if self.backstop is None:
            return None
        st = self.settings
        now, nxt = self.backstop.assess([(x_s, u, s), (x_p, u, s + st.cycle_s)])
        best = now.best
        cyc.backstop = {"best": best.escape.name, "clearance_m": best.clearance_m,
                        "pv": best.pv, "clears": len(now.clearing),
                        "clears_next": len(nxt.clearing), "wall_s": now.wall_s,
                        "cpu_s": now.cpu_s}
        return now, nxt

    def _verified(self, sol: Solution | None) -> bool:
        """Whether a feasible NLP plan keeps the clearance by the backstop's check.

        Its nodes, chords and terminal ray, by :func:`~avoidopt.control.backstop.plan_clearance`
        (code that shares nothing with the optimiser), to :data:`NLP_TOL_M`.
        """
        if not is_feasible(sol):
            return False
        if self.backstop is None or isinstance(sol, EscapeSolution):
            return True
        if not np.all(np.isfinite(sol.x)):
            return False
        d, _, _ = plan_clearance(self.clearance, sol.x, sol.t0_s + sol.t_s,
                                 self.data.margin_m)
        return d >= self.data.margin_m - NLP_TOL_M

    def _fires(self, cyc: Cycle, tte: float, sol: Solution, late: bool, budget: Budget,
               x_p: np.ndarray, u: np.ndarray, s: float) -> bool:
        """Whether the trigger fires at ``s`` under a threat ``tte`` (s) away; probes if asked.

        ``last_chance`` probes the state one cycle on (``x_p``), unless this cycle's own
        solve said a converged "no" or left no time; a probe that finds a plan in time is
        kept ready for the next cycle.
        """
        st = self.settings
        if st.trigger.mode == "time_to_entry":
            return tte <= st.trigger.time_to_entry_s
        if not late and not is_feasible(sol):  # a "no" now: nothing to wait for
            cyc.probe = {"t0_s": s + st.cycle_s, "status": "not run",
                         "late": False, "why": "no plan from this cycle's state"}
            return True
        if budget.exhausted:  # no time to confirm a plan one cycle on
            cyc.probe = {"t0_s": s + st.cycle_s, "status": "not run", "late": True}
            return True
        spent, cpu = budget.spent_s, budget.spent_cpu_s
        probe = self.probe(x_p, u, s + st.cycle_s, budget)
        cyc.probe = {"t0_s": s + st.cycle_s, "kind": st.trigger.probe,
                     "status": probe.status, "iterations": probe.iterations,
                     "solve_s": probe.timings["solve_s"], "init": probe.init,
                     "wall_s": budget.spent_s - spent,
                     "cpu_s": budget.spent_cpu_s - cpu, "late": not budget.answered}
        if probe.slack:  # the soft problem's least penetration (gauge)
            cyc.probe["penetration"] = probe.safety.largest_slack
        # a late probe is no signal either way: with no plan known to exist one cycle
        # on, the plan in hand is taken now
        fire = not budget.answered or not is_feasible(probe)
        if not fire:  # ready for the next cycle, if its state is this one
            self.ready = probe
        return fire

    def _decide(self, cyc: Cycle, sol: Solution, ready: Solution | None, late: bool,
                fire: bool, escapes: tuple[Library, Library] | None = None
                ) -> tuple[Solution, bool]:
        """The plan to fly if the trigger fires, and whether it still does.

        A late plan (deadline enforced), a "no" or a plan the backstop's check rejects
        gives way to the plan the last cycle's probe found from this state; with none,
        to the backstop's best escape. When no escape clears now but one does from the
        next cycle's state, and the reference keeps the clearance until then, the
        trigger waits a cycle for it; when none clears either way, the escape of least
        penetration is flown (unless the NLP's least penetration keeps more). Without
        the backstop a late plan lets the pilot fly on.
        """
        if not fire:
            return sol, fire
        enforced = late and self.settings.deadline != "none"
        if not enforced and self._verified(sol):
            return sol, fire
        if self._verified(ready):
            return ready, fire
        if escapes is not None:
            now, nxt = escapes
            best = now.best
            tte = cyc.time_to_entry_s
            if (not best.clears and nxt.any_clears and tte is not None
                    and tte > self.settings.cycle_s):
                cyc.action = ("trigger due, no plan: the backstop waits a cycle (an escape "
                              "clears from the next cycle's state)")
                cyc.backstop["deferred"] = True
                return sol, False
            if (not best.clears and not enforced and sol.x is not None and len(sol.x)
                    and np.all(np.isfinite(sol.x))):
                d, _, _ = plan_clearance(self.clearance, sol.x, sol.t0_s + sol.t_s,
                                         self.data.margin_m)
                if d > best.clearance_m:  # the NLP's least penetration keeps more
                    return sol, fire
            reasons = [("the NLP plan is late" if is_feasible(sol) else "the NLP solve is late")
                       if enforced else "the NLP plan fails the check" if is_feasible(sol)
                       else "no NLP plan"]
            if cyc.probe and cyc.probe.get("late"):
                reasons.append("the probe was late or skipped")
            why = "; ".join(reasons)
            cyc.backstop["engaged"] = True
            cyc.backstop.setdefault("why", why)
            return EscapeSolution(best, cyc.plan_t0_s, self.data.dt_s, self.ac,
                                  self.data.u_rate), fire
        if enforced:
            cyc.action = "trigger due, plan late: the pilot flies on"
            return sol, False
        return sol, fire

    def _trigger(self, cyc: Cycle, flown: Solution, sol: Solution, tte: float | None,
                 s: float) -> None:
        """The override takes over at ``s`` with the plan of ``flown``."""
        self.plan = make_plan(flown, self.ac)
        self.plans.append(self.plan)
        cyc.adopted = True
        if self.flight.tracker is not None:
            self.flight.tracker.reset()
        backstop = isinstance(flown, EscapeSolution)
        self.triggers.append({"t_s": s, "plan_status": flown.status,
                              "plan_from": ("backstop" if backstop else "solve"
                                            if flown is sol else "probe"),
                              "time_to_entry_s": tte, "threat_pv": cyc.threat_pv,
                              "mode": self.settings.trigger.mode,
                              **({"escape": flown.assessment.to_record(),
                                  "why": cyc.backstop.get("why")} if backstop else {})})
        if backstop:
            a = flown.assessment
            cyc.action = (f"trigger: backstop {a.escape.name} ({cyc.backstop.get('why')})"
                          if a.clears else
                          f"trigger: backstop {a.escape.name}, the least penetration "
                          f"(no escape clears: {a.clearance_m:.1f} m from {a.pv})")
            return
        cyc.action = ("trigger" if flown is sol and is_feasible(sol)
                      else "trigger without a plan" if flown is sol
                      else "trigger: the plan the last cycle's probe found")

    def _override_cycle(self) -> None:
        """The override flies the plan: solve from it; adopt a new plan or keep it; fly."""
        st, t, x, plan = self.settings, self.t, self.x, self.plan
        assert plan is not None
        s = t + st.t_d_s
        t1 = min(t + st.cycle_s, plan.end_s, st.duration_s)
        if s < plan.end_s - EPS_S:
            budget = self.budget()
            sol = self.solve(self.flight.state_on(plan, s), plan.input_at(s), s, budget=budget)
            late = not budget.answered
            cyc = Cycle(t, s, "override", sol.status, sol.iterations,
                        sol.timings["solve_s"], sol.init, wall_s=budget.spent_s,
                        cpu_s=budget.spent_cpu_s, late=late)
            escape = isinstance(plan.sol, EscapeSolution)
            if not is_feasible(sol):
                cyc.action = "failed: kept the plan flown"
                cyc.message = _message(sol)
            elif late and st.deadline != "none":
                cyc.action = "late: kept the plan flown"
            elif (escape or not is_feasible(plan.sol)) and not self._verified(sol):
                cyc.action = "the plan fails the check: kept the plan flown"
            elif (st.replan or escape or not is_feasible(plan.sol)) and s <= t1 + EPS_S:
                # the new plan starts at s; a plan replaces a least penetration or an escape
                cyc.action = ("adopted" if st.replan else "adopted: an NLP plan replaces "
                              "the backstop" if escape else "adopted: a plan at last")
                x = self.flight.fly_plan(plan, t, s, x)
                t = s
                plan = self.plan = make_plan(sol, self.ac)
                self.plans.append(plan)
                cyc.adopted = True
                t1 = min(t1, plan.end_s)
            self.cycles.append(cyc)
        self.x = self.flight.fly_plan(plan, t, t1, x)
        self.t = t1
        if t1 >= plan.end_s - EPS_S:
            self.u_prev = plan.sol.u_f.copy()
            self.plan = None
            if self.cycles:
                last = self.cycles[-1]
                last.action = (last.action + "; " if last.action else "") + "override ends"


def simulate(problem: AvoidanceProblem, settings: Simulation | None = None,
             init: str | None = None, progress: Callable[[float], None] | None = None,
             episodes_at_once: int = 1) -> Episode:
    """Run one receding-horizon episode (see :class:`Simulator`)."""
    return Simulator(problem, settings, init, progress, episodes_at_once).run()
