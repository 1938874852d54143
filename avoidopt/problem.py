"""Compile once, solve many: the user-facing problem object.

>>> import avoidopt
>>> problem = avoidopt.compile("hemisphere")
>>> solution = problem.solve()
>>> solution.status
'optimal'

An orchestrator: the model is :mod:`avoidopt.ocp`'s, the NLP and its cache
:mod:`avoidopt.nlp`'s, guesses :mod:`avoidopt.guess` types, the answer a ``Solution``.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt import ocp
from avoidopt.errors import Problem as InputProblem
from avoidopt.errors import ScenarioError
from avoidopt.extension import ModelWatch
from avoidopt.guess import FromRecord, Reference, Separating, Shift, Turn, Warm, Zero
from avoidopt.nlp import IpoptResult, load_into_model, solve_nlp
from avoidopt.nlp.cache import compile_cached, structure_key
from avoidopt.nlp.codegen import attach_library
from avoidopt.ocp import readout
from avoidopt.ocp.culling import Culling, cull, near_misses, reach_radius_m
from avoidopt.ocp.envelope import envelope
from avoidopt.ocp.initial import apply_separating_duals, turn_trajectory
from avoidopt.ocp.tightening import Tightening, tightening
from avoidopt.records.guess import as_guess
from avoidopt.scenario import Scenario, load_scenario, scenario_hash
from avoidopt.shapes import CanonicalPV
from avoidopt.soft import solve_soft
from avoidopt.solution import Solution, SolveContext, assess
from avoidopt.warmstart import (
    SHIFTED_WARM_START_OPTIONS,
    WARM_START_OPTIONS,
    multipliers,
    same_nlp,
    shifted_multipliers,
)

LIBRARY_WAIT_S = 300.0
"""Longest wait (s) for a background build of the C library
(:meth:`AvoidanceProblem.wait_for_library`)."""


class AvoidanceProblem:
    """A scenario compiled once: Pyomo model plus compiled NLP, re-solvable with new data.

    Attributes:
        scenario: The scenario it was compiled from.
        data: Its resolved numbers, with the PVs in the model.
        model: The Pyomo model (``model.x``, ``model.u``, ``model.y``, ``model.eta``, ...).
        nlp: The compiled NLP (``nlp.key``: its structure key).
        timings: ``build_s`` and ``compile_s``.
    """

    def __init__(self, scenario: Scenario, soft: bool = False):
        self.scenario = scenario
        self.frontend = scenario.solver.frontend
        """Who calls Ipopt (``solver.frontend``: ``cyipopt``, ``c``, None for the default)."""
        self.soft = soft  # exclusions with slack and an exact penalty
        self.stop: np.ndarray | None = None
        """A shared C ``int`` flag: once nonzero, a running solve stops at its next Ipopt
        iteration (status ``stopped``); :mod:`avoidopt.control.second` sets it."""
        self._soft: AvoidanceProblem | None = None
        self._hard: AvoidanceProblem | None = None  # the hard problem of a soft twin
        self._exclusive = 0  # depth of exclusive(): the model is avoidopt's alone
        self.scene: ocp.OCPData = ocp.resolve(scenario)  # every PV of the scene
        self.x0, self.u0 = self.scene.x0, self.scene.u0
        self.t0_s = 0.0  # time of x0 on the scene's clock: where moving PVs are
        self._moving = any(pv.is_moving for pv in self.scene.pvs)
        self._bounds()
        self.culling = self._cull(frozenset())
        self._build(self.culling.kept)

    def _bounds(self) -> None:
        """Envelope, tightening and reach radius of the current x(t0), u(t0).

        The reach uses the largest airspeed bound of the envelope in force (an overspeed
        start widens it), plus the culling margin and the clearance.
        """
        d = self.scene
        self.envelope = envelope(d, self.x0, self.u0)
        self.tightening: Tightening = tightening(d.aircraft, d.dt_s, d.integrator, self.envelope,
                                                 d.margin_m, d.between_nodes)
        self.reach_m = reach_radius_m(self.envelope.speed_max_mps, d.N * d.dt_s,
                                      self.scenario.culling.margin_m + self.tightening.clearance_m)

    def _cull(self, always: frozenset[str]) -> Culling:
        if not self.scenario.culling.enabled:
            return Culling(float("inf"), self.scene_pvs, ())
        return cull(self.scene_pvs, self.x0[:3], self.reach_m, self.scene.N * self.scene.dt_s,
                    always, self._ceiling_m())

    def _ceiling_m(self) -> float:
        """Altitude (m) a PV at rest must stay below to be left out: the floor less the clearance.

        The floor is the lowest altitude bound of any node in the envelope in force, when
        the terminal flight-path angle may not be negative (the ray then never descends);
        otherwise there is none.
        """
        env = self.envelope
        if env.x_lb[-1, 3] < 0.0:
            return -np.inf
        return float(np.min(env.x_lb[:, 2])) - self.tightening.clearance_m

    def _build(self, pvs: tuple, reason: str = "") -> None:
        """Build and compile the model holding ``pvs`` (a structure change)."""
        if reason:
            self.watch.refuse_rebuild(reason)
        penalty = self.scenario.solver.soft_penalty if self.soft else None
        self.data: ocp.OCPData = replace(self.scene, pvs=tuple(pvs), soft_penalty=penalty)
        t = time.perf_counter()
        self.model = ocp.build_model(self.data, name=self.scenario.label)
        self._set_condition()
        ocp.apply_reference(self.model)
        build_s = time.perf_counter() - t
        self.nlp, self._library = compile_cached(self.model, structure_key(self.data.structure()),
                                                 self.scenario.solver.codegen)
        self.watch = ModelWatch(self.model)  # the user's changes to it from now on
        self.timings = {"build_s": build_s, "compile_s": self.nlp.compile_s}

    def _set_condition(self) -> None:
        self.x_ref, self.u_ref = ocp.set_initial_condition(
            self.model, self.data, self.x0, self.u0, self.envelope, self.tightening.clearance_m)

    def _use_library(self) -> None:
        """Switch to the C library once its background build has put it in place."""
        if self._library is not None and self._library.is_file():
            with contextlib.suppress(OSError, RuntimeError):
                attach_library(self.nlp, self._library)
            self._library = None

    def wait_for_library(self, timeout_s: float = LIBRARY_WAIT_S) -> None:
        """Wait until the C library being built in the background is in use.

        For a loop held to deadlines: its solves are then timed on the library, not on
        CasADi's virtual machine beside a running compiler. Gives up after ``timeout_s``
        or when the build ends without a library.
        """
        library = self._library
        end = time.monotonic() + timeout_s
        while (library is not None and not library.is_file()
               and (library.parent / ".building").exists() and time.monotonic() < end):
            time.sleep(0.05)
        self._use_library()

    @functools.cached_property
    def scenario_hash(self) -> str:
        """The scenario's hash, once: the scenario is frozen."""
        return scenario_hash(self.scenario)

    @property
    def scene_pvs(self) -> tuple:
        """Every PV of the scene, moving ones where they are at ``t0_s``."""
        if not self._moving:
            return self.scene.pvs
        return tuple(pv.at(self.t0_s) for pv in self.scene.pvs)

    @property
    def model_pv_names(self) -> frozenset[str]:
        """Names of the PVs in the current model."""
        return frozenset(pv.name for pv in self.data.pvs)

    def set_state(self, x0: np.ndarray | None = None, u0: np.ndarray | None = None,
                  t0_s: float | None = None) -> None:
        """Set x(t0) and u(t0) (SI, rad), the time t0 (s), and recompute the reference.

        ``t0_s`` places moving PVs (centre + velocity * t0) and is kept until set again.
        No rebuild, unless the new position brings a left-out PV within reach.
        """
        self.x0 = self.x0 if x0 is None else np.asarray(x0, float)
        self.u0 = self.u0 if u0 is None else np.asarray(u0, float)
        self._bounds()
        if t0_s is not None and float(t0_s) != self.t0_s:
            self.t0_s = float(t0_s)
            if self._moving:
                by_name = {pv.name: pv for pv in self.scene.pvs}
                moved = tuple(by_name[pv.name].at(self.t0_s) for pv in self.data.pvs)
                for pv in moved:
                    if pv.is_moving:
                        ocp.set_pv(self.model, pv)
                self.data = replace(self.data, pvs=moved)
        culling = self._cull(self.model_pv_names)
        if {pv.name for pv in culling.kept} - self.model_pv_names:
            self.culling = culling
            self._build(culling.kept, "a culled PV coming within reach")
        else:
            self.culling = replace(culling, kept=self.data.pvs,
                                   dropped=tuple((pv, d) for pv, d in culling.dropped
                                                 if pv.name not in self.model_pv_names))
        self._set_condition()

    def set_pv(self, pv: CanonicalPV) -> None:
        """Replace the scene's PV of the same name (``pv`` as at scene time 0).

        The model, the culling, the soft twin and the records follow: the next solve and
        its verdict are against the new PV. A new shape whose polar map has a nonzero
        where the model has none rebuilds the model.

        Raises:
            KeyError: For a name the scene does not have.
        """
        if pv.name not in {p.name for p in self.scene.pvs}:
            raise KeyError(f"no PV named {pv.name!r} in the scene")
        self.scene = replace(self.scene, pvs=tuple(pv if p.name == pv.name else p
                                                   for p in self.scene.pvs))
        self._moving = any(p.is_moving for p in self.scene.pvs)
        if pv.name in self.model_pv_names:
            placed = pv.at(self.t0_s)
            pvs = tuple(placed if p.name == pv.name else p for p in self.data.pvs)
            try:
                ocp.set_pv(self.model, placed)
                self.data = replace(self.data, pvs=pvs)
            except ValueError:  # another zero pattern: another structure
                self._build(pvs, f"PV {pv.name!r} changing shape")
        self.set_state()  # bounds, culling and reference with the new scene
        if self._soft is not None:
            self._soft.set_pv(pv)

    def move_pv(self, name: str, center_m: np.ndarray | None = None,
                velocity_mps: np.ndarray | None = None) -> None:
        """Move a PV: its centre (m) where it is now (at ``t0_s``) and its velocity (m/s)."""
        by_name = {p.name: p for p in self.scene.pvs}
        if name not in by_name:
            raise KeyError(f"no PV named {name!r} in the scene")
        pv = by_name[name]
        v = pv.velocity if velocity_mps is None else np.asarray(velocity_mps, float)
        now = pv.center + self.t0_s * pv.velocity if center_m is None else np.asarray(
            center_m, float)
        self.set_pv(replace(pv, center=now - self.t0_s * v, velocity=v))

    def initialise(self, init: Any = "reference") -> str:
        """Set the initial guess; returns the label of the guess used.

        ``init`` is a :data:`~avoidopt.guess.Guess` or its name, a result record or its
        path. A :class:`Warm` or :class:`Shift` of another NLP structure falls back to
        the reference.
        """
        guess, (m, d) = as_guess(init, self.scenario.source), (self.model, self.data)
        if (isinstance(guess, Shift) and guess.by_name is None
                and not same_nlp(self.nlp, guess.solution)):
            guess = replace(guess, by_name=self._values_by_name(guess.solution))
        match guess:
            case Shift() if (same_nlp(self.nlp, guess.solution)
                             and 0 < (k := guess.steps(d.dt_s)) <= d.N):
                by_var = dict(zip(map(id, self.nlp.variables), guess.solution.ipopt.x, strict=True))
                ocp.apply_shift(m, d, lambda v: float(by_var.get(id(v), 0.0)), k)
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
                apply_separating_duals(m, d)
            case Zero():
                ocp.apply_zero(m)
            case Turn():
                ocp.apply_trajectory(m, *turn_trajectory(d, self.x0, self.u0, guess.side))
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
        """Solve from x(t0) = ``x0`` with pilot input ``u0`` (defaults: the scenario's).

        Args:
            x0: Initial state (6,), SI units, angles in rad.
            u0: Initial input (3,): alpha (rad), mu (rad), throttle.
            init: Initial guess (default: the scenario's ``init``); see :meth:`initialise`.
            options: Ipopt options on top of the scenario's.
            t0_s: Time of ``x0`` on the scene's clock (s), for moving PVs (default: as before).
            soft_fallback: When no safe plan is found, or x(t0) lies inside a PV, solve the
                soft problem instead (default: the scenario's ``solver.soft_fallback``).
        """
        self.sync()
        if x0 is not None or u0 is not None or t0_s is not None:
            self.set_state(x0, u0, t0_s)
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

    def sync(self) -> None:
        """Compile the user's changes to ``model`` since the last solve, if any.

        Every solve does this first (:mod:`avoidopt.extension`), except inside
        :meth:`exclusive`, where no user code can have changed the model.
        """
        if self._exclusive or (self._hard is not None and self._hard._exclusive):
            return
        if (nlp := self.watch.sync(self.model, self.nlp, self.envelope,
                                   self.data.pvs)) is not self.nlp:
            self.nlp, self._library = nlp, None

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[AvoidanceProblem]:
        """Solve many times with no user code between the solves: check for changes once.

        The model (and its soft twin's) is compared with what its NLP was compiled from on
        entry, not before every solve inside (about 3 ms each on the trap): for a caller
        that runs no user code until it leaves, as :func:`~avoidopt.control.loop.simulate`
        between its cycles. A change made inside is neither compiled nor refused there (a
        changed bound of ``x``, ``u`` or ``u_f`` is overwritten by the next solve); a
        structural one is compiled into the first solve after the block.
        """
        self.sync()
        if self._soft is not None:
            self._soft.sync()
        self._exclusive += 1
        try:
            yield self
        finally:
            self._exclusive -= 1

    @property
    def soft_twin(self) -> AvoidanceProblem:
        """The soft problem of the same scenario (built on first use)."""
        if self._soft is None:
            self._soft = AvoidanceProblem(self.scenario, soft=True)
            self._soft._hard = self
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

    def _values_by_name(self, sol: Solution) -> dict[str, float] | None:
        """The point of ``sol`` by variable name, if it solved a problem of this family.

        The family is this problem, its soft twin and (for a twin) its hard problem. Their
        variables are named alike; the twin adds the slacks.
        """
        for p in (self, self._soft, self._hard):
            if p is not None and same_nlp(p.nlp, sol):
                return dict(zip((v.name for v in p.nlp.variables), sol.ipopt.x.tolist(),
                                strict=True))
        return None

    def _solve_soft(self, options: dict[str, Any] | None, why: str, inside: tuple[str, ...],
                    hard: Solution | None = None) -> Solution:
        self.soft_twin.set_state(self.x0, self.u0, self.t0_s)
        return solve_soft(self.soft_twin, options, why, inside, hard)

    def _options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        opts = dict(self.scenario.solver.ipopt)
        if self.scenario.solver.max_wall_time_s is not None:
            opts["max_wall_time"] = float(self.scenario.solver.max_wall_time_s)
        return {**opts, **(options or {})}

    def _solve_hard(self, init: Any, options: dict[str, Any] | None) -> Solution:
        """Solve this problem, re-adding culled PVs that the plan comes near.

        Near: a node, a chord or the terminal ray within the clearance of the PV.
        """
        guess = as_guess(self.scenario.init if init is None else init, self.scenario.source)
        opts = self._options(options)
        added: list[str] = list(self.culling.added)
        while True:  # ends: every round moves at least one culled PV into the model
            label = self.initialise(guess)
            applied = label != Reference.label  # else it fell back to the reference
            warm, warm_options = None, WARM_START_OPTIONS
            if applied and isinstance(guess, Warm):
                warm = multipliers(self.nlp, guess.solution)
            elif applied and isinstance(guess, Shift) and guess.duals:
                warm = shifted_multipliers(self.model, self.nlp, guess.solution,
                                           guess.steps(self.data.dt_s))
                warm_options = SHIFTED_WARM_START_OPTIONS
            if warm is None:
                res = solve_nlp(self.nlp, options=opts, option_source=self.scenario.source,
                                frontend=self.frontend, stop=self.stop)
            else:  # primal-dual warm start from a solution of the same compiled NLP
                mult_g, zl, zu = warm
                res = solve_nlp(self.nlp, options={**warm_options, **opts},
                                mult_g=mult_g, mult_x_L=zl, mult_x_U=zu,
                                option_source=self.scenario.source,
                                frontend=self.frontend, stop=self.stop)
            load_into_model(self.model, self.nlp, res)
            sol = self._solution(res, label)
            hits = near_misses(self.culling.dropped, sol.x, sol.t_s,
                               self.tightening.clearance_m)
            if not hits:
                break
            # the plan comes near a left-out PV: put it in the model and solve again
            added += hits
            self.culling = replace(self._cull(self.model_pv_names | set(hits)),
                                   added=tuple(added))
            self._build(self.culling.kept, f"the plan coming near culled {', '.join(hits)}")
        sol.culling = self.culling
        return sol

    def adopt(self, res: IpoptResult, label: str, key: str, x0: np.ndarray, u0: np.ndarray,
              t0_s: float) -> Solution | None:
        """The solution of ``res``: this problem solved from ``x0``, ``u0`` at ``t0_s`` elsewhere.

        Another process (:mod:`avoidopt.control.second`) solved a copy of this problem and
        sent Ipopt's answer; it is loaded into this model as if solved here. None when the
        NLP solved there is not this one (``key``: a culled PV was re-added on one side).
        """
        self.set_state(x0, u0, t0_s)
        if key != self.nlp.key or len(res.x) != self.nlp.n or self.watch.extensions:
            return None
        load_into_model(self.model, self.nlp, res)
        sol = self._solution(res, label)
        sol.culling = self.culling
        sol.inside = self._inside()
        return sol

    def _inside(self) -> tuple[str, ...]:
        """The PVs that x(t0) lies inside (gauge below 1)."""
        return tuple(pv.name for pv in self.data.pvs if pv.gauge(self.x0[:3]) < 1.0)

    def _solution(self, res: IpoptResult, label: str) -> Solution:
        m, d, nlp = self.model, self.data, self.nlp
        x, u, u_f = readout.trajectory(m)
        y, eta = readout.duals(m)
        ctx = SolveContext.of(self.scenario, d, nlp, self.envelope, self.scene,
                              self.scenario_hash)
        return Solution(res.status, assess(res.status, d.pvs, x, d.t_s, readout.slacks(m)),
                        res.message, res.iterations, res.objective, d.t_s, x, u, u_f,
                        self.x_ref.copy(), y, eta, label,
                        {**self.timings, "solve_s": res.solve_s, "callback_s": res.callback_s},
                        res, ctx, self.tightening, nlp_key=nlp.key, t0_s=self.t0_s,
                        x0=self.x0.copy(), u0=self.u0.copy(), backend=nlp.backend)


def compile(scenario: Scenario | str | Path) -> AvoidanceProblem:  # noqa: A001
    """Build and compile the avoidance problem of a scenario (object, path or built-in name)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return AvoidanceProblem(scenario)
