"""Compile once, solve many: the user-facing problem object.

>>> import avoidopt
>>> problem = avoidopt.compile("hemisphere")
>>> solution = problem.solve()
>>> solution.status
'optimal'

An orchestrator: the compiled model and its state are
:mod:`avoidopt.compiled`'s, the model :mod:`avoidopt.ocp`'s, the NLP and its cache
:mod:`avoidopt.nlp`'s, guesses :mod:`avoidopt.guess` types, the answer a ``Solution``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt import ocp
from avoidopt.compiled import CompiledProblem
from avoidopt.errors import Problem as InputProblem
from avoidopt.errors import ScenarioError
from avoidopt.guess import (
    Detour,
    Escape,
    FromRecord,
    Reference,
    Separating,
    Shift,
    Turn,
    Warm,
    Zero,
)
from avoidopt.nlp import IpoptResult, Termination, solve_nlp
from avoidopt.ocp import near, readout
from avoidopt.ocp.culling import near_misses
from avoidopt.ocp.initial import apply_separating_duals, turn_trajectory
from avoidopt.records.guess import as_guess
from avoidopt.scenario import Scenario, load_scenario
from avoidopt.soft import solve_soft
from avoidopt.solution import Solution, SolveContext, assess
from avoidopt.warmstart import same_nlp, shift_primal, warm_start


class AvoidanceProblem(CompiledProblem):
    """A scenario compiled once: Pyomo model plus compiled NLP, re-solvable with new data.

    The model and its state (:meth:`set_state`, :meth:`set_pv`, :meth:`move_pv`,
    :meth:`exclusive`) are :class:`~avoidopt.compiled.CompiledProblem`'s; this adds the
    solves: the guess, the hard solve with culled PVs re-added, the soft fallback and
    its twin, the adoption of a result solved elsewhere.
    """

    def initialise(self, init: Any = "reference") -> str:
        """Set the initial guess; returns the label of the guess used.

        ``init`` is a :data:`~avoidopt.guess.Guess` or its name, a result record or its
        path. A :class:`Warm` or :class:`Shift` of another NLP structure falls back to
        the reference. With slots (:mod:`avoidopt.ocp.slots`), a slot holding another PV than
        in the solution shifted or warm-started from starts at its separating duals.
        """
        guess = as_guess(init, self.scenario.source)
        label = self._apply_guess(guess)
        if isinstance(guess, Shift | Warm) and label != Reference.label:
            moved = self._moved_slots(guess.solution)
            if moved:
                apply_separating_duals(self.model, replace(self.model_data, pvs=moved))
        return label

    def _moved_slots(self, sol: Solution) -> tuple:
        """The model's slot PVs (``slot<k>``) that hold another PV than when ``sol`` was solved."""
        if self.slots is None:
            return ()
        before = sol.slots or ()
        return tuple(pv for k, pv in enumerate(self.model_data.pvs)
                     if k >= len(before) or before[k] != self.slots.held[k])

    def _apply_guess(self, guess: Any) -> str:
        """Apply a guess (:meth:`initialise`); the label of the guess used."""
        m, d = self.model, self.data
        if (isinstance(guess, Shift) and guess.by_name is None
                and not same_nlp(self.nlp, guess.solution)):
            guess = replace(guess, by_name=self._values_by_name(guess.solution))
        match guess:
            case Shift() if (same_nlp(self.nlp, guess.solution)
                             and 0 < (k := guess.steps(d.dt_s)) <= d.N):
                shift_primal(m, d, self.nlp, guess.solution.ipopt.x, k)
                return f"{guess.label}:{k}"
            case Shift(by_name=dict() as by_name) if 0 < (k := guess.steps(d.dt_s)) <= d.N:
                ocp.apply_shift(m, d, lambda v: float(by_name.get(v.name, 0.0)), k)
                for v in (*m.s_node.values(), *m.s_ray.values()):
                    v.set_value(0.0)
                return f"{guess.label}:{k}"
            case Warm() if same_nlp(self.nlp, guess.solution):
                for v, val in zip(self.nlp.variables, guess.solution.ipopt.x, strict=True):
                    v.set_value(float(val), skip_validation=True)
                return guess.label
            case Separating():
                ocp.apply_reference(m)
                apply_separating_duals(m, self.model_data)
            case Zero():
                ocp.apply_zero(m)
            case Turn():
                ocp.apply_trajectory(m, *turn_trajectory(d, self.x0, self.u0, guess.side))
            case Escape():
                from avoidopt.control.backstop import apply_escape
                return apply_escape(self)
            case Detour():
                from avoidopt.detour import apply_detour
                return apply_detour(self)
            case FromRecord():
                if guess.x.shape != (d.N + 1, 6):
                    raise ScenarioError([InputProblem(
                        guess.source, "trajectory",
                        f"has {guess.x.shape[0]} nodes, problem has {d.N + 1}")])
                ocp.apply_trajectory(m, guess.x, guess.u, guess.u_f)
            case _:  # the reference, or a start from another structure
                ocp.apply_reference(m)
                return Reference.label
        return guess.label

    def solve(self, x0: np.ndarray | None = None, u0: np.ndarray | None = None,
              init: Any = None, options: dict[str, Any] | None = None,
              t0_s: float | None = None, soft_fallback: bool | None = None) -> Solution:
        """Solve from x(t0) = ``x0`` with pilot input ``u0`` at ``t0_s``.

        What is not given is the standing state's: the last :meth:`set_state`'s, else the
        scenario's. A state given here is for this solve only.

        Args:
            x0: Initial state (6,), SI units, angles in rad.
            u0: Initial input (3,): alpha (rad), mu (rad), throttle.
            init: Initial guess (default: the scenario's ``init``); see :meth:`initialise`.
            options: Ipopt options on top of the scenario's.
            t0_s: Time of ``x0`` on the scene's clock (s), for moving PVs.
            soft_fallback: When no safe plan is found, or x(t0) lies inside a PV, solve the
                soft problem instead (default: the scenario's ``solver.soft_fallback``).
        """
        self.sync()
        want = [v if v is not None else s for v, s in zip((x0, u0, t0_s), self.standing,
                                                           strict=True)]
        if not all(np.array_equal(w, c) for w, c in zip(want, (self.x0, self.u0, self.t0_s),
                                                        strict=True)):
            self._move_to(*want)  # this solve's state; the standing one stays
        self._use_library()
        if soft_fallback is None:  # the soft twin would not have the user's extensions
            soft_fallback = (self.scenario.solver.soft_fallback and not self.soft
                             and not self.watch.extensions)
        inside = self._inside()
        if inside and soft_fallback:  # detected before solving: no safe plan exists
            return self._solve_soft(options, f"x(t0) inside {', '.join(inside)}", inside)
        sol = self._solve_hard(init, options)
        sol.inside = inside
        # not after a time limit: the time is gone
        if soft_fallback and not sol.is_feasible and sol.termination != "time_limit":
            return self._solve_soft(options, f"hard solve ended {sol.status}", inside, sol)
        return sol

    @property
    def soft_twin(self) -> AvoidanceProblem:
        """The soft problem of this scene: built on first use and whenever its PVs are not."""
        if self._soft is not None and self._soft.scene_key != self.scene_key:
            self._soft = None  # not of this scene (edited apart): built again, never used
        if self._soft is None:
            twin = AvoidanceProblem(self.scenario, soft=True)
            for pv in self.edited.values():  # set or moved from Python before the twin
                twin.set_pv(pv)
            self._soft, twin._hard = twin, self
        return self._soft

    def solve_least_penetration(self, x0: np.ndarray, u0: np.ndarray, t0_s: float,
                                init: Any, options: dict[str, Any] | None = None) -> Solution:
        """Solve the soft problem from ``x0``, ``u0`` at ``t0_s`` and guess ``init`` only.

        Its answer is definite where the hard problem's is not: converged with every slack
        within :data:`~avoidopt.solution.SLACK_TOL`, a plan exists (status ``optimal``);
        converged with a larger slack, the least penetration from this guess is that slack
        (status ``infeasible``). Ipopt proves the hard problem infeasible in hundreds of
        iterations, when at all; this takes tens.
        """
        twin = self.soft_twin
        twin.set_state(x0, u0, t0_s)
        return twin.solve(init=init, options=options, soft_fallback=False)

    def _solve_soft(self, options: dict[str, Any] | None, why: str, inside: tuple[str, ...],
                    hard: Solution | None = None) -> Solution:
        twin = self.soft_twin
        twin.set_state(self.x0, self.u0, self.t0_s)
        return solve_soft(twin, options, why, inside, hard)

    def _options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        opts = dict(self.scenario.solver.ipopt)
        if self.scenario.solver.max_wall_time_s is not None:
            opts["max_wall_time"] = float(self.scenario.solver.max_wall_time_s)
        return {**opts, **(options or {})}

    def _solve_hard(self, init: Any, options: dict[str, Any] | None) -> Solution:
        """Solve this problem, re-adding culled PVs that the plan comes near.

        Near: a node, a chord or the terminal ray within the clearance of the PV. A solve
        that reaches its time limit ends the rounds: another round would have no time
        left, its point is never flown, and a PV added for it would only grow the model.
        """
        guess = as_guess(self.scenario.init if init is None else init, self.scenario.source)
        opts = self._options(options)
        added: list[str] = list(self.culling.added)
        rounds = self.culling.rounds
        if isinstance(guess, Escape | Detour):  # the active set about the guess: it starts there
            from avoidopt.detour import cover_guess
            rounds = cover_guess(self, guess, rounds)
        pairs = near.Rounds(self)  # rows only near the path (culling.rows_near_m)
        while True:  # ends: every round moves at least one culled PV or pair into the model
            label = self.initialise(guess)
            # with ``warm``: a primal-dual start from a solution of the same compiled NLP
            warm, warm_options = warm_start(self, guess, label != Reference.label)
            mult_g, zl, zu = warm or (None, None, None)
            res = solve_nlp(self.nlp, options=opts if warm is None else {**warm_options, **opts},
                            mult_g=mult_g, mult_x_L=zl, mult_x_U=zu,
                            option_source=self.scenario.source, frontend=self.frontend,
                            stop=self.stop, **pairs.start())
            self._load(res)
            sol = self._solution(res, label)
            if sol.termination == Termination.TIME_LIMIT:  # the time is gone: no round
                break
            if (not (self._reach_held(sol.x) and self._park_held(sol.x, sol.t_s))
                    or pairs.missed(sol.x)):  # a pair without rows came near: rows for it
                continue  # built again with every row, parked again or rows added: again
            hits = near_misses(self.culling.dropped, sol.x, sol.t_s,
                               self.tightening.clearance_m)
            if sol.is_feasible and not hits:
                self.last_path = sol.x.copy()
            if not hits:
                break
            # the plan comes near a left-out PV: put it in the model (with those in the
            # corridor about this plan) and solve again
            added += hits
            before = self.model_pv_names
            culling = self._cull(before | set(hits), (sol.x,))
            rounds = (*rounds, tuple(pv.name for pv in culling.kept if pv.name not in before))
            self.culling = replace(culling, added=tuple(added), rounds=rounds)
            self._place(self.culling.kept, f"the plan coming near culled {', '.join(hits)}")
        sol.culling = pairs.recorded(self._culling_now())
        return sol

    def adopt(self, res: IpoptResult, label: str, key: str, x0: np.ndarray, u0: np.ndarray,
              t0_s: float, held: tuple[str | None, ...] | None = None) -> Solution | None:
        """The solution of ``res``: this problem solved from ``x0``, ``u0`` at ``t0_s`` elsewhere.

        Another process (:mod:`avoidopt.control.second`) solved a copy of this problem and
        sent Ipopt's answer; it is loaded into this model as if solved here. None when the
        NLP solved there is not this one (``key``, the :attr:`solve_key` there: a culled PV
        was re-added on one side, or their slots hold other PVs), or when its plan comes near
        a PV left out of this model. ``held``, the PV each slot held there: where the slots
        are alike, this model first holds this scene's PVs of those names as there did
        (each process's active set has its own history).
        """
        self._move_to(x0, u0, t0_s)  # this answer's state; the standing one stays
        if key != self.solve_key and held is not None and self._follow(tuple(held)):
            self._culled_at = None  # the next set_state culls afresh
        if key != self.solve_key or len(res.x) != self.nlp.n or self.watch.extensions:
            return None
        self._load(res)
        sol = self._solution(res, label)
        if (not (self._reach_held(sol.x) and self._park_held(sol.x, sol.t_s))
                or near_misses(self.culling.dropped, sol.x, sol.t_s, self.tightening.clearance_m)
                or near.missed_there(self, res.x, sol.x)):  # rows near its path only there
            return None
        sol.culling = self._culling_now()
        sol.inside = self._inside()
        return sol

    def _solution(self, res: IpoptResult, label: str) -> Solution:
        m, d, nlp = self.model, self.data, self.nlp
        x, u, u_f = readout.trajectory(m)
        y, eta = readout.duals(m)
        slacks = readout.slacks(m)
        if self.slots is not None:  # by slot -> by the PV each holds (parked ones left out)
            y, eta, slacks = (self.slots.names(v) for v in (y, eta, slacks))
        ctx = SolveContext.of(self.scenario, d, nlp, self.envelope, self.scene,
                              self.scenario_hash)
        return Solution(res.status, assess(res.status, d.pvs, x, d.t_s, slacks),
                        res.message, res.iterations, res.objective, d.t_s, x, u, u_f,
                        self.x_ref.copy(), y, eta, label,
                        {**self.timings, "solve_s": res.solve_s, "callback_s": res.callback_s},
                        res, ctx, self.tightening, nlp_key=nlp.key,
                        slots=None if self.slots is None else self.slots.held, t0_s=self.t0_s,
                        var_names=None if self.slots is None else nlp.variable_names(),
                        x0=self.x0.copy(), u0=self.u0.copy(), backend=nlp.backend)


def compile(scenario: Scenario | str | Path) -> AvoidanceProblem:  # noqa: A001
    """Build and compile the avoidance problem of a scenario (object, path or built-in name)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return AvoidanceProblem(scenario)
