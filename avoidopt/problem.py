"""Compile once, solve many: the user-facing problem object.

>>> import avoidopt
>>> problem = avoidopt.compile("hemisphere")
>>> solution = problem.solve()
>>> solution.status
'optimal'
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.aircraft.simulate import simulate_held
from avoidopt.errors import Problem as InputProblem
from avoidopt.errors import ScenarioError
from avoidopt.nlp import CompiledNLP, IpoptResult, compile_model, load_into_model, solve_nlp
from avoidopt.nlp import cache as nlp_cache
from avoidopt.nlp import codegen as codegen_mod
from avoidopt.nlp.codegen import attach_library
from avoidopt.ocp import (
    OCPData,
    apply_reference,
    apply_shift,
    apply_trajectory,
    apply_zero,
    build_model,
    resolve,
    set_initial_condition,
    set_pv,
)
from avoidopt.ocp.culling import Culling, cull, near_misses, reach_radius_m
from avoidopt.ocp.envelope import envelope
from avoidopt.ocp.tightening import Tightening, tightening
from avoidopt.scenario import Scenario, load_scenario

WARM_START_OPTIONS: dict[str, str | float] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_bound_frac": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_slack_bound_frac": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_init": 1e-4,
}
"""Ipopt options for a primal-dual warm start from a previous solution."""

SLACK_TOL = 1e-6
"""Largest exclusion slack (gauge units) a soft solution may have and still count as safe."""

_DYNAMIC_FIELDS = {"name", "description", "initial_state", "initial_input", "init", "simulation"}
"""Scenario fields that only set NLP parameters, variable bounds or the initial guess."""


@dataclass(frozen=True)
class Shift:
    """Initial guess: a previous :class:`Solution` shifted forward by ``elapsed_s`` seconds.

    Attributes:
        solution: A solution of the same compiled problem.
        elapsed_s: Time since that solution's t0 (s); rounded to whole intervals.
    """

    solution: Solution
    elapsed_s: float
    duals: bool = False
    """Also start Ipopt from the solution's multipliers, shifted the same way."""


@dataclass
class Solution:
    """One solve of the avoidance problem, in SI units.

    Attributes:
        status: ``optimal``, ``acceptable``, ``infeasible``, ``iteration_limit``, ``time_limit``
            or ``error``.
        message: Ipopt's message.
        iterations: Ipopt iterations.
        objective: Cost (11) at the solution.
        t_s: Node times (N + 1,), s.
        x: States (N + 1, 6): xc, yc, zc (m), gamma, chi (rad), V (m/s).
        u: Inputs (N, 3): alpha (rad), mu (rad), throttle.
        u_f: Terminal input (3,).
        x_ref: Reference trajectory (N + 1, 6).
        y: Node duals per PV name, (N + 1, 3) in 1/m (absent for PVs in primal form).
        eta: Terminal-ray dual per PV name, (3,) in 1/m.
        init: Initialisation used.
        timings: Seconds: ``build_s``, ``compile_s``, ``solve_s``, ``callback_s``.
        ipopt: The raw driver result.
        culling: Which PVs were in the model and which were left out.
    """

    status: str
    message: str
    iterations: int
    objective: float
    t_s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_f: np.ndarray
    x_ref: np.ndarray
    y: dict[str, np.ndarray]
    eta: dict[str, np.ndarray]
    init: str
    timings: dict[str, float]
    ipopt: IpoptResult = field(repr=False)
    culling: Culling | None = None
    nlp_id: int = 0
    t0_s: float = 0.0
    """Time of node 0 on the scene's clock (s); node times are ``t0_s + t_s``."""
    x0: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """x(t0) of the solve (SI, rad)."""
    u0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """u(t0) of the solve."""
    inside: tuple[str, ...] = ()
    """PVs that hold x(t0): no safe plan can exist."""
    slack: dict[str, float] | None = None
    """Largest exclusion slack per PV (gauge units) when the soft problem was solved."""
    problem: AvoidanceProblem | None = field(default=None, repr=False)
    """The compiled problem this solution belongs to (the soft one after a fallback)."""
    backend: str = "sx"
    """How the NLP's functions were evaluated: ``sx`` (CasADi's virtual machine) or ``c``
    (the generated library); the iterates are the same either way."""
    tightening: Tightening | None = None
    """The clearance every node, chord and the terminal ray kept (m), and its parts."""

    @property
    def is_optimal(self) -> bool:
        """Whether Ipopt reported an optimal point."""
        return self.status == "optimal"


class AvoidanceProblem:
    """A scenario compiled once: Pyomo model plus compiled NLP, re-solvable with new data.

    Attributes:
        scenario: The scenario it was compiled from.
        data: Its resolved numbers.
        model: The Pyomo model (``model.x``, ``model.u``, ``model.y``, ``model.eta``, ...).
        nlp: The compiled NLP.
        timings: ``build_s`` and ``compile_s``.
    """

    def __init__(self, scenario: Scenario, soft: bool = False):
        self.scenario = scenario
        self.soft = soft  # exclusions with slack and an exact penalty
        self._soft: AvoidanceProblem | None = None
        self.scene: OCPData = resolve(scenario)  # every PV of the scene
        self.x0, self.u0 = self.scene.x0, self.scene.u0
        self.t0_s = 0.0  # time of x0 on the scene's clock: where moving PVs are
        self._moving = any(pv.is_moving for pv in self.scene.pvs)
        self._bounds()
        self.culling = self._cull(self.x0, frozenset())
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

    def _cull(self, x0: np.ndarray, always: frozenset[str]) -> Culling:
        pvs = self.scene_pvs
        if not self.scenario.culling.enabled:
            return Culling(float("inf"), pvs, ())
        return cull(pvs, x0[:3], self.reach_m, self.scene.N * self.scene.dt_s, always)

    def _build(self, pvs: tuple) -> None:
        """Build and compile the model holding ``pvs`` (a structure change)."""
        penalty = self.scenario.solver.soft_penalty if self.soft else None
        self.data: OCPData = replace(self.scene, pvs=tuple(pvs), soft_penalty=penalty)
        t = time.perf_counter()
        self.model = build_model(self.data, name=self.scenario.label)
        self.x_ref, self.u_ref = set_initial_condition(self.model, self.data, self.x0, self.u0,
                                                       self.envelope,
                                                       self.tightening.clearance_m)
        apply_reference(self.model)
        build_s = time.perf_counter() - t
        key = structure_key(self.scenario, tuple(pvs)) + ("-soft" if self.soft else "")
        self.nlp, self._library = compile_cached(self.model, key, self.scenario.solver.codegen)
        self.timings = {"build_s": build_s, "compile_s": self.nlp.compile_s}

    def _use_library(self) -> None:
        """Switch to the C library once its background build has put it in place."""
        if self._library is not None and self._library.is_file():
            with contextlib.suppress(OSError, RuntimeError):
                attach_library(self.nlp, self._library)
            self._library = None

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
                        set_pv(self.model, pv)
                self.data = replace(self.data, pvs=moved)
        culling = self._cull(self.x0, self.model_pv_names)
        if {pv.name for pv in culling.kept} - self.model_pv_names:
            self.culling = culling
            self._build(culling.kept)
        else:
            self.culling = replace(culling, kept=self.data.pvs,
                                   dropped=tuple((pv, d) for pv, d in culling.dropped
                                                 if pv.name not in self.model_pv_names))
        self.x_ref, self.u_ref = set_initial_condition(self.model, self.data, self.x0, self.u0,
                                                       self.envelope,
                                                       self.tightening.clearance_m)

    def initialise(self, init: str | dict[str, Any] | Solution | Shift = "reference") -> str:
        """Set the initial guess: ``reference``, ``zero``, a result record or its path.

        A :class:`Solution` of this compiled problem sets its primal point here, and
        :meth:`solve` also starts Ipopt from its multipliers (``WARM_START_OPTIONS``).
        """
        m = self.model
        if isinstance(init, Shift):
            warm = self._warm_point(init.solution)
            steps = round(init.elapsed_s / self.data.dt_s)
            if warm is None or not 0 < steps <= self.data.N:
                return self.initialise("reference")
            by_var = dict(zip(map(id, self.nlp.variables), warm[0], strict=True))
            apply_shift(m, self.data, lambda v: float(by_var.get(id(v), 0.0)), steps)
            return f"shift:{steps}"
        if isinstance(init, Solution):
            warm = self._warm_point(init)
            if warm is None:  # a solution of another structure: no use as a start
                return self.initialise("reference")
            for v, val in zip(self.nlp.variables, warm[0], strict=True):
                v.set_value(float(val), skip_validation=True)
            return "solution"
        if isinstance(init, str) and init in ("reference", "zero"):
            (apply_reference if init == "reference" else apply_zero)(m)
            return init
        if isinstance(init, str) and init in ("turn:1", "turn:-1"):
            apply_trajectory(m, *self._turn(float(init.split(":")[1])))
            return init
        record = init
        label = "result"
        if isinstance(init, str | Path):
            path = Path(init)
            source = Path(self.scenario.source)
            if not path.is_absolute() and source.is_file():
                path = source.parent / path  # a scenario's init is relative to its file
            label = str(path)
            try:
                record = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ScenarioError([InputProblem(label, "init", f"cannot read result: {exc}")]) \
                    from None
        try:
            traj = record["trajectory"]
            x = np.column_stack([traj[s] for s in STATE_NAMES])
            u = np.column_stack([traj[c] for c in INPUT_NAMES])[:-1]
            u_f = np.asarray(record["terminal_input"], float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ScenarioError(
                [InputProblem(label, "trajectory", f"not a result record: {exc}")]) from None
        if x.shape != (self.data.N + 1, 6):
            raise ScenarioError([InputProblem(label, "trajectory",
                                              f"has {x.shape[0]} nodes, problem has "
                                              f"{self.data.N + 1}")])
        apply_trajectory(m, x, u, u_f)
        return f"result:{label}"

    def solve(self, x0: np.ndarray | None = None, u0: np.ndarray | None = None,
              init: str | dict[str, Any] | Solution | Shift | None = None,
              options: dict[str, Any] | None = None, t0_s: float | None = None,
              soft_fallback: bool | None = None) -> Solution:
        """Solve from x(t0) = ``x0`` with pilot input ``u0`` (defaults: the scenario's).

        Args:
            x0: Initial state (6,), SI units, angles in rad.
            u0: Initial input (3,): alpha (rad), mu (rad), throttle.
            init: Initial guess (default: the scenario's ``init``).
            options: Ipopt options on top of the scenario's.
            t0_s: Time of ``x0`` on the scene's clock (s), for moving PVs (default: as before).
            soft_fallback: When no safe plan is found, or x(t0) lies inside a PV, solve the
                soft problem instead (default: the scenario's ``solver.soft_fallback``).
        """
        if x0 is not None or u0 is not None or t0_s is not None:
            self.set_state(x0, u0, t0_s)
        self._use_library()
        if soft_fallback is None:
            soft_fallback = self.scenario.solver.soft_fallback and not self.soft
        inside = tuple(pv.name for pv in self.data.pvs if pv.gauge(self.x0[:3]) < 1.0)
        if inside and soft_fallback:  # detected before solving: no safe plan exists
            return self._solve_soft(init, options, inside)
        sol = self._solve_hard(init, options)
        sol.inside = inside
        # not after a time limit: the time is gone
        if soft_fallback and sol.status not in ("optimal", "acceptable", "time_limit"):
            return self._solve_soft(init, options, inside, hard=sol)
        return sol

    def _solve_soft(self, init: Any, options: dict[str, Any] | None, inside: tuple[str, ...],
                    hard: Solution | None = None) -> Solution:
        """The soft problem from the same state: the least-bad manoeuvre."""
        if self._soft is None:
            self._soft = AvoidanceProblem(self.scenario, soft=True)
        sub = self._soft
        sub.set_state(self.x0, self.u0, self.t0_s)
        # from zero first: from the reference (deep inside) the penalised problem stalls
        # (measured: 72 iterations from zero, 500+ from the reference, 500 m from a tower);
        # head-on at a symmetric PV both stall on the saddle: then from turns either way
        sol = sub.solve(init="zero", options=options, soft_fallback=False)
        for guess in ("reference", "turn:1", "turn:-1"):
            if sol.status in ("optimal", "acceptable"):
                break
            sol = sub.solve(init=guess, options=options, soft_fallback=False)
        sol.inside = inside
        worst = max(sol.slack.values(), default=0.0) if sol.slack else 0.0
        why = (f"x(t0) inside {', '.join(inside)}" if inside else
               f"hard solve ended {hard.status}" if hard is not None else "")
        if sol.status in ("optimal", "acceptable") and worst > SLACK_TOL:
            sol.status = "infeasible"
            sol.message = (f"no safe plan ({why}): least penetration found by the soft "
                           f"problem, largest slack {worst:.3g}; Ipopt: {sol.message}")
        else:
            sol.message = f"soft problem ({why}): {sol.message}"
        if hard is not None:
            sol.timings["hard_solve_s"] = hard.timings["solve_s"]
            sol.timings["hard_iterations"] = float(hard.iterations)
        return sol

    def _solve_hard(self, init: Any, options: dict[str, Any] | None) -> Solution:
        """Solve this problem, re-adding culled PVs that the plan comes near.

        Near: a node, a chord or the terminal ray within the clearance of the PV.
        """
        init = self.scenario.init if init is None else init
        opts = dict(self.scenario.solver.ipopt)
        if self.scenario.solver.max_wall_time_s is not None:
            opts["max_wall_time"] = float(self.scenario.solver.max_wall_time_s)
        opts.update(options or {})
        added: list[str] = list(self.culling.added)
        while True:  # ends: every round moves at least one culled PV into the model
            used = self.initialise(init)
            warm = self._warm_point(init) if used == "solution" else None
            if used.startswith("shift:") and init.duals:
                warm = self._shifted_multipliers(init.solution, int(used.split(":")[1]))
            if warm is None:
                res = solve_nlp(self.nlp, options=opts, option_source=self.scenario.source)
            else:  # primal-dual warm start from a solution of the same compiled NLP
                _, mult_g, zl, zu = warm
                res = solve_nlp(self.nlp, options={**WARM_START_OPTIONS, **opts},
                                mult_g=mult_g, mult_x_L=zl, mult_x_U=zu,
                                option_source=self.scenario.source)
            load_into_model(self.model, self.nlp, res)
            sol = self._solution(res, used)
            hits = near_misses(self.culling.dropped, sol.x, sol.t_s,
                               self.tightening.clearance_m)
            if not hits:
                break
            # the plan comes near a left-out PV: put it in the model and solve again
            added += hits
            always = self.model_pv_names | set(hits)
            self.culling = replace(self._cull(self.x0, frozenset(always)), added=tuple(added))
            self._build(self.culling.kept)
        sol.culling = self.culling
        return sol

    def _turn(self, side: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference with the bank rolled to ``side`` * mu_max at the rate limit.

        A guess that breaks a symmetric head-on approach.
        """
        d = self.data
        u = np.tile(self.u0, (d.N, 1))
        step = d.u_rate[1] * d.dt_s
        target = side * d.u_ub[1]
        mu = float(self.u0[1])
        for k in range(d.N):
            mu = float(np.clip(target, mu - step, mu + step))
            u[k, 1] = mu
        x = simulate_held(d.aircraft, self.x0, u, d.dt_s, d.integrator)
        return x, u

    # components whose first index is a node or an interval: their entries move with a shift
    _NODE_INDEXED = ("x", "u", "y_w", "y_t", "continuity", "input_rate", "gamma_rate",
                     "node_exclusion", "segment_exclusion", "node_polar", "node_polar_box",
                     "node_polar_total")

    def _shifted_multipliers(self, sol: Solution, steps: int):
        """Multipliers of ``sol`` moved forward by ``steps`` nodes.

        Returns ``(None, mult_g, mult_x_L, mult_x_U)``; entries shifted past the end are
        zero, entries of components without a node index keep their values.
        """
        warm = self._warm_point(sol)
        if warm is None:
            return None
        _, mult_g, zl, zu = warm

        def shifted(items, values):
            where = {}
            for n, item in enumerate(items):
                comp = item.parent_component()
                where[(comp.local_name, item.index())] = n
            out = np.zeros_like(values)
            for n, item in enumerate(items):
                comp = item.parent_component()
                idx = item.index()
                if comp.local_name in self._NODE_INDEXED:
                    idx = (idx[0] + steps, *idx[1:]) if isinstance(idx, tuple) else idx + steps
                    src = where.get((comp.local_name, idx))
                    out[n] = values[src] if src is not None else 0.0
                else:
                    out[n] = values[n]
            return out

        variables = self.nlp.variables
        return (None, shifted(self.nlp.constraints, mult_g), shifted(variables, zl),
                shifted(variables, zu))

    def _warm_point(self, sol: Solution):
        """``(x, mult_g, mult_x_L, mult_x_U)`` of ``sol`` if it solved this very NLP."""
        r = sol.ipopt
        if sol.nlp_id != id(self.nlp) or r.x.shape != (self.nlp.n,):
            return None
        return r.x, r.mult_g, r.mult_x_L, r.mult_x_U

    def _solution(self, res: IpoptResult, init: str) -> Solution:
        m, d = self.model, self.data
        x = np.array([[pyo.value(m.x[i, s]) for s in STATE_NAMES] for i in m.I])
        u = np.array([[pyo.value(m.u[k, c]) for c in INPUT_NAMES] for k in m.K])
        u_f = np.array([pyo.value(m.u_f[c]) for c in INPUT_NAMES])
        # y = G w and eta = G w from the polar coordinates, without evaluating Pyomo
        # expressions (that took 10 % of a hemisphere solve)
        G = {j: np.array([[m.pv_G[j, a, dd].value for dd in m.D] for (jj, a) in m.W if jj == j])
             for j in m.J}
        y = {j: np.array([[m.y_w[i, j, a].value for a in range(len(G[j]))] for i in m.I]) @ G[j]
             for j in m.J_dual}
        eta = {j: np.array([m.eta_w[j, a].value for a in range(len(G[j]))]) @ G[j] for j in m.J}
        timings = {**self.timings, "solve_s": res.solve_s, "callback_s": res.callback_s}
        slack = None
        if self.soft:
            slack = {j: max([pyo.value(m.s_node[i, j]) for i in m.I] + [pyo.value(m.s_ray[j])])
                     for j in m.J}
        return Solution(res.status, res.message, res.iterations, res.objective, d.t_s, x, u,
                        u_f, self.x_ref.copy(), y, eta, init, timings, res,
                        nlp_id=id(self.nlp), t0_s=self.t0_s, x0=self.x0.copy(),
                        u0=self.u0.copy(), slack=slack, problem=self,
                        backend=self.nlp.backend, tightening=self.tightening)


def _code_fingerprint() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def structure_key(scenario: Scenario, pvs: tuple | None = None) -> str:
    """Hash of everything that shapes the compiled NLP.

    That is the scenario without its initial state, input, guess, Ipopt options and PV
    list, plus the atom structure of the PVs in the model (``pvs``, default all: names,
    norms and row counts; centres, velocities and shape matrices are parameters), the
    aircraft data and avoidopt's own code. Scenes that differ only in PVs left out by
    culling, or in where their PVs are, share a key.
    """
    import casadi

    dump = scenario.model_dump(mode="json",
                               exclude=_DYNAMIC_FIELDS | {"prohibited_volumes", "footprints",
                                                          "culling"})
    dump["solver"].pop("ipopt", None)
    dump["solver"].pop("max_wall_time_s", None)
    dump["solver"].pop("codegen", None)  # same NLP; the C library joins the same entry
    pvs = scenario.pvs if pvs is None else pvs
    shapes = [{"name": pv.name, "atoms": [[a.norm, a.H.shape[0]] for a in pv.atoms]}
              for pv in pvs]
    blob = json.dumps({"scenario": dump, "pvs": shapes,
                       "aircraft": scenario.aircraft_data.model_dump(),
                       "code": _code_fingerprint(), "casadi": casadi.__version__},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def compile_cached(model: pyo.ConcreteModel, key: str,
                   codegen: bool | str | None = None) -> tuple[CompiledNLP, Path | None]:
    """Load the compiled NLP from the on-disk cache, or compile and store it.

    ``codegen`` is the scenario's ``solver.codegen`` (see :mod:`avoidopt.nlp.codegen`):
    with ``auto`` a cached C library is used at once, and after a cold compile one is
    built in the background; with ``True`` it is built now if missing.

    Returns:
        The NLP, and the library being built in the background (None if none is).
    """
    how = codegen_mod.mode(codegen)
    folder = nlp_cache.default_cache_dir()
    nlp = None
    if folder is not None:
        nlp = nlp_cache.load(model, key, folder, lazy=how != "off")
    if nlp is None:
        nlp = compile_model(model)
        if folder is not None:
            # a read-only or full cache folder costs speed, not correctness
            with contextlib.suppress(OSError):
                nlp_cache.store(nlp, key, folder)
    entry = folder / key if folder is not None and (folder / key).is_dir() else None
    if how == "on" and nlp.backend != "c":
        library = entry / codegen_mod.LIBRARY if entry is not None else None
        if library is None or not library.is_file():
            with contextlib.suppress(OSError):
                library = codegen_mod.build_library(
                    nlp, library or Path(tempfile.mkdtemp(prefix="avoidopt-")) / "nlp.so")
        if library is not None and library.is_file():
            codegen_mod.attach_library(nlp, library)
    elif how == "auto" and nlp.backend != "c" and entry is not None:
        library = entry / codegen_mod.LIBRARY
        if library.is_file():
            codegen_mod.attach_library(nlp, library)
        elif codegen_mod.start_build(nlp, entry) or (entry / ".building").exists():
            return nlp, library  # being built, here or by another process
    return nlp, None


def compile(scenario: Scenario | str | Path) -> AvoidanceProblem:  # noqa: A001
    """Build and compile the avoidance problem of a scenario (object, path or built-in name)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return AvoidanceProblem(scenario)
