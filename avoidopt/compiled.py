"""A scenario's Pyomo model and compiled NLP, kept in step with the state it is solved from.

x(t0), u(t0) and t0 set the envelope, the tightening, the reach and the culling; a PV
coming within reach (or a PV the user replaces with another shape) rebuilds the model,
anything else only changes its parameters. With the active set in force, the model is
built for slots (:mod:`avoidopt.ocp.slots`): a PV joining or leaving the active set takes
or frees a slot, and only a type running out of slots rebuilds. The C library built in
the background is attached once it is in place. The user's own changes to the model are
compiled before each solve (:mod:`avoidopt.extension`), or once for a block of solves
(:meth:`CompiledProblem.exclusive`). :class:`~avoidopt.problem.AvoidanceProblem` solves it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from avoidopt import ocp
from avoidopt.extension import ModelWatch
from avoidopt.nlp.cache import compile_cached, structure_key
from avoidopt.nlp.codegen import attach_library, building
from avoidopt.nlp.compile import CompiledNLP
from avoidopt.nlp.ipopt import IpoptResult, load_into_model
from avoidopt.ocp.active import carried, corridor
from avoidopt.ocp.culling import Culling, cull, reach_radius_m
from avoidopt.ocp.envelope import envelope
from avoidopt.ocp.reach import first_rows, reach_holds
from avoidopt.ocp.slots import Slots, slot_type
from avoidopt.ocp.tightening import Tightening, tightening
from avoidopt.placement import SlotPlacement
from avoidopt.scenario import Scenario, scenario_hash
from avoidopt.shapes import CanonicalPV
from avoidopt.warmstart import same_nlp

LIBRARY_WAIT_S = 300.0
"""Longest wait (s) for a background build of the C library
(:meth:`CompiledProblem.wait_for_library`)."""


class CompiledProblem(SlotPlacement):
    """A scenario's Pyomo model and compiled NLP, in step with x(t0), u(t0), t0 and its PVs.

    Attributes:
        scenario: The scenario it was compiled from.
        data: Its resolved numbers, with the PVs in the model.
        slots: The model's slots and the PV each holds (None: no active set, the model's
            PVs are the PVs by name).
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
        self._soft: CompiledProblem | None = None
        self._hard: CompiledProblem | None = None  # the hard problem of a soft twin
        self._exclusive = 0  # depth of exclusive(): the model is avoidopt's alone
        self._unwritten: tuple[CompiledNLP, IpoptResult] | None = None  # see _load
        self.scene: ocp.OCPData = ocp.resolve(scenario)  # every PV of the scene
        self.x0, self.u0 = self.scene.x0, self.scene.u0
        self.t0_s = 0.0  # time of x0 on the scene's clock: where moving PVs are
        self.standing = (self.x0, self.u0, self.t0_s)
        """x(t0), u(t0) and t0 (s) a solve given none starts from (:meth:`set_state`)."""
        self._moving = any(pv.is_moving for pv in self.scene.pvs)
        self.slots: Slots | None = None
        self._types: dict[str, str] = {}  # slot type of each PV placed, by name
        self._culled_at: tuple | None = None  # the state the culling is of
        self._slot_pvs: tuple[CanonicalPV, ...] = ()  # with slots: the PVs the model holds
        self.changes = {"rebuilds": 0, "placements": 0}
        """How often the model was built anew, and how often a new set of PVs only took
        slots (:mod:`avoidopt.ocp.slots`)."""
        self._backstop: tuple | None = None  # (scene PVs, Backstop) for the escape guess
        self.edited: dict[str, CanonicalPV] = {}  # PVs set or moved from Python, by name
        self._scene_key: str | None = None  # see scene_key
        self._rows_by_reach = True  # until a plan leaves the reach (_reach_held)
        self.last_path: np.ndarray | None = None
        """Node states (N + 1, 6), SI, of the last plan found, for the active set's
        corridor (:mod:`avoidopt.ocp.active`)."""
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

    def _cull(self, always: frozenset[str], paths: tuple[np.ndarray, ...] = (),
              carry: frozenset[str] = frozenset()) -> Culling:
        """The PVs in reach, then of those the active set near ``paths`` and the reference.

        ``paths`` (node states (N + 1, 6), SI, on this solve's node times) widen the
        corridor of the reference and :attr:`last_path` (:mod:`avoidopt.ocp.active`).
        ``always`` are kept in any case; of ``carry`` (the PVs in the model), those the
        reference or the last plan still pass near (:func:`~avoidopt.ocp.active.carried`).
        """
        opts = self.scenario.culling
        if not opts.enabled:
            return Culling(float("inf"), self.scene_pvs, ())
        d = self.scene
        reached = cull(self.scene_pvs, self.x0[:3], self.reach_m, d.N * d.dt_s, always,
                       self._ceiling_m())
        if len(reached.kept) <= opts.active_above:
            return reached
        reference = replace(d, x0=self.x0, u0=self.u0).reference()[0]
        recent = [] if self.last_path is None else [self.last_path]
        held = always | carried(reached, carry, [reference, *recent], d.t_s,
                                self.tightening.clearance_m)
        return corridor(reached, [reference, *recent, *paths], d.t_s,
                        self.tightening.clearance_m, opts.corridor_m, opts.active_above,
                        held, self.x0[:3])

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

    def _build(self, pvs: tuple, reason: str = "", growth: float = 1.0) -> None:
        """Build and compile the model holding ``pvs`` (a structure change).

        With the active set in force (``culling.corridor_m`` set), the model has slots,
        ``growth`` times as many of each type as ``pvs`` need.
        """
        if reason:
            self.watch.refuse_rebuild(reason)
        penalty = self.scenario.solver.soft_penalty if self.soft else None
        self.data: ocp.OCPData = replace(self.scene, pvs=tuple(pvs), soft_penalty=penalty)
        self.slots = None
        if self.culling.corridor_m is not None:
            self.slots = Slots.layout(self.data.pvs, self._types_of(pvs), self.x0[:3], growth,
                                      self._need(pvs), heading_rad=float(self.x0[4]))
            if not self.slots.park_clear(self.x0[:3], self.reach_m, self.tightening.clearance_m):
                self.slots = Slots.layout(self.data.pvs, self._types, self.x0[:3], 1.0,
                                          self._need(pvs))  # no free slot to park
            self._slot_pvs = self.slots.model_pvs(pvs)
        built = self.model_data
        self.changes["rebuilds"] += 1
        t = time.perf_counter()
        self.model = ocp.build_model(built, name=self.scenario.label)
        self._set_condition()
        ocp.apply_reference(self.model)
        build_s = time.perf_counter() - t
        self.nlp, self._library = compile_cached(self.model, structure_key(built.structure()),
                                                 self.scenario.solver.codegen)
        self.watch = ModelWatch(self.model)  # the user's changes to it from now on
        self.timings = {"build_s": build_s, "compile_s": self.nlp.compile_s}

    def _values_by_name(self, sol) -> dict[str, float] | None:
        """The point of ``sol`` by variable name, if it solved a problem of this family.

        The family: this problem, its soft twin (with slacks) and a twin's hard problem;
        with slots, also this scenario's solutions before a rebuild, by the names they kept.
        """
        for p in (self, self._soft, self._hard):
            if p is not None and same_nlp(p.nlp, sol):
                return dict(zip((v.name for v in p.nlp.variables), sol.ipopt.x.tolist(),
                                strict=True))
        names = getattr(sol, "var_names", None)
        if (names is not None and len(names) == len(sol.ipopt.x)
                and sol.context.scenario_hash == self.scenario_hash):
            return dict(zip(names, sol.ipopt.x.tolist(), strict=True))
        return None

    def _culling_now(self) -> Culling:
        """The culling, with the model's slots: how many, and how many no PV held."""
        if self.slots is None:
            return self.culling
        return replace(self.culling, slots=len(self.slots.held), parked=self.slots.parked)

    @property
    def model_data(self) -> ocp.OCPData:
        """What the model holds: :attr:`data`; with slots, their PVs and first rows."""
        if self.slots is None:
            return self.data
        return replace(self.data, pvs=self._slot_pvs, rows_from=self.slots.firsts)

    def _need(self, pvs: tuple) -> dict[str, int] | None:
        """Each PV's first row from x(t0) (:mod:`avoidopt.ocp.reach`); None: every row.

        With the active set in force and ``culling.rows_by_reach``, until a plan left the
        reach (:meth:`_reach_held`).
        """
        if not (self.scenario.culling.rows_by_reach and self._rows_by_reach):
            return None
        d = self.scene
        return first_rows(tuple(pvs), self.x0[:3], self.envelope.speed_max_mps, d.dt_s, d.N,
                          self.tightening.clearance_m)

    def _reach_held(self, x: np.ndarray) -> bool:
        """Whether a plan (node states) kept within the reach the rows were left out by.

        If not, the rows are no longer left out: the model is built again with every row
        and False returned (solve again).
        """
        if self.slots is None or not self.slots.firsts or not any(self.slots.firsts):
            return True
        if reach_holds(x, self.x0[:3], self.envelope.speed_max_mps, self.scene.dt_s):
            return True
        self._rows_by_reach = False
        try:
            self._build(self.data.pvs, "a plan beyond the reach its rows were left out by")
        except BaseException:  # not rebuilt (a model the user extended): rows still left out
            self._rows_by_reach = True
            raise
        return False

    @property
    def solve_key(self) -> str:
        """What a solve's point belongs to: the NLP, its slots' PVs and the scene's PVs.

        The NLP's structure key, which PV each slot holds, and :attr:`scene_key`. A point
        of another assignment of the same slots, or of a scene edited otherwise, is a
        point for other PVs.
        """
        slots = "" if self.slots is None else f"/{self.slots.digest()}"
        return f"{self.nlp.key}{slots}/{self.scene_key}"

    @property
    def scene_key(self) -> str:
        """A fingerprint of every PV of the scene, names and numbers, as edited from Python."""
        if self._scene_key is None:  # the fields alone: not the caches a PV fills in use
            h = hashlib.sha1()
            for pv in self.scene.pvs:
                h.update(repr((pv.name, pv.kind, pv.radius_m, pv.top_above_center_m)).encode())
                for part in (pv.center, pv.velocity, *(
                        np.asarray(getattr(a, f.name), float) for a in pv.atoms
                        for f in dataclasses.fields(a))):
                    h.update(np.ascontiguousarray(part, float).tobytes())
                h.update(repr([type(a).__name__ for a in pv.atoms]).encode())
            self._scene_key = h.hexdigest()[:12]
        return self._scene_key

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
               and building(library.parent) and time.monotonic() < end):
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

        ``t0_s`` places moving PVs (centre + velocity * t0). The state is kept until set
        again: a solve given no state starts from it (from the scenario's until then).
        No rebuild, unless the new position brings a left-out PV within reach.
        """
        sx, su, st = self.standing  # what is not given stays as it stands
        self._move_to(sx if x0 is None else x0, su if u0 is None else u0,
                      st if t0_s is None else t0_s)
        self.standing = (self.x0, self.u0, self.t0_s)

    def _move_to(self, x0: np.ndarray | None = None, u0: np.ndarray | None = None,
                 t0_s: float | None = None) -> None:
        """:meth:`set_state` for one solve: the standing state stays as it was."""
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
                        self._write_pv(pv)
                self.data = replace(self.data, pvs=moved)
                if self.slots is not None:
                    self._slot_pvs = self.slots.model_pvs(moved)
        at = (self.x0.tobytes(), self.u0.tobytes(), self.t0_s)
        if at != self._culled_at:  # the same state again (the race's adopt): culled already
            self._recull()
            self._culled_at = at
        self._park_clear()
        self._set_condition()

    def _recull(self) -> None:
        """The culling at the new state, and the PVs in the model after it."""
        if self.slots is not None:  # the active set carries over while in reach
            culling = self._cull(frozenset(), carry=self.model_pv_names)
            closer = not self.slots.fit(self._need(self.data.pvs))
            if {pv.name for pv in culling.kept} != self.model_pv_names or closer:
                self.culling = culling
                self._place(culling.kept, "a PV closer than its slot's first row"
                            if closer else "a PV joining the active set")
            else:
                self.culling = replace(culling, kept=self.data.pvs)
            return
        culling = self._cull(self.model_pv_names)
        if {pv.name for pv in culling.kept} - self.model_pv_names:
            # a rebuild in any case: the PVs in reach and in the corridor now, no others
            self.culling = self._cull(frozenset())
            self._build(self.culling.kept, "a culled PV coming within reach")
        else:
            self.culling = replace(culling, kept=self.data.pvs,
                                   dropped=tuple((pv, d) for pv, d in culling.dropped
                                                 if pv.name not in self.model_pv_names))

    def set_pv(self, pv: CanonicalPV) -> None:
        """Replace the scene's PV of the same name (``pv`` as at scene time 0).

        The model, the culling, the soft twin and the records follow: the next solve and
        its verdict are against the new PV. A new shape of another structure
        (:func:`~avoidopt.ocp.data.pv_structure`: its atoms' norms, a p-norm's order among
        them, and rows, or its polar map's zeros) rebuilds the model.

        Raises:
            KeyError: For a name the scene does not have.
        """
        if pv.name not in {p.name for p in self.scene.pvs}:
            raise KeyError(f"no PV named {pv.name!r} in the scene")
        saved = (self.scene, self._moving, dict(self.edited), dict(self._types))
        try:
            self._set_pv(pv)
        except BaseException:  # refused (a rebuild of an extended model): nothing changed
            self.scene, self._moving, self.edited, self._types = saved
            self._scene_key = self._culled_at = None
            raise
        if self._soft is not None:
            self._soft.set_pv(pv)

    def _set_pv(self, pv: CanonicalPV) -> None:
        """:meth:`set_pv` in this problem (not its twin)."""
        self.scene = replace(self.scene, pvs=tuple(pv if p.name == pv.name else p
                                                   for p in self.scene.pvs))
        self._moving = any(p.is_moving for p in self.scene.pvs)
        self._types.pop(pv.name, None)  # its shape, and so its slot type, may be another
        self.edited[pv.name] = pv
        self._scene_key = None
        self._culled_at = None  # another scene: cull again
        if pv.name in self.model_pv_names:
            placed = pv.at(self.t0_s)
            pvs = tuple(placed if p.name == pv.name else p for p in self.data.pvs)
            # its structure (everything a row bakes in: atoms' norms and rows, the polar
            # map's zeros) against the model's: the slot's type, or the PV it was built for
            built = (self.slots.types[self.slots.held.index(pv.name)] if self.slots is not None
                     else slot_type(next(p for p in self.data.pvs if p.name == pv.name)))
            try:
                if slot_type(placed) != built:
                    raise ValueError("another structure")
                self._write_pv(placed)
                self.data = replace(self.data, pvs=pvs)
                if self.slots is not None:
                    self._slot_pvs = self.slots.model_pvs(pvs)
            except ValueError:  # another structure
                self._build(pvs, f"PV {pv.name!r} changing shape")
        self._move_to()  # bounds, culling and reference with the new scene

    def move_pv(self, name: str, center_m: np.ndarray | None = None,
                velocity_mps: np.ndarray | None = None) -> None:
        """Move a PV: its centre (m) where it is now and its velocity (m/s).

        Now is the standing state's time (:meth:`set_state`), not a one-off solve's.
        """
        by_name = {p.name: p for p in self.scene.pvs}
        if name not in by_name:
            raise KeyError(f"no PV named {name!r} in the scene")
        pv = by_name[name]
        v = pv.velocity if velocity_mps is None else np.asarray(velocity_mps, float)
        t_now = float(self.standing[2])
        now = pv.center + t_now * pv.velocity if center_m is None else np.asarray(
            center_m, float)
        self.set_pv(replace(pv, center=now - t_now * v, velocity=v))

    def sync(self) -> None:
        """Compile the user's changes to ``model`` since the last solve, if any.

        Every solve does this first (:mod:`avoidopt.extension`), except inside
        :meth:`exclusive`, where no user code can have changed the model.
        """
        if self._exclusive or (self._hard is not None and self._hard._exclusive):
            return
        if (nlp := self.watch.sync(self.model, self.nlp, self.envelope,
                                   self.model_data.pvs)) is not self.nlp:
            self.nlp, self._library = nlp, None

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[CompiledProblem]:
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
            if not self._exclusive:
                self._write_multipliers()
                if self._soft is not None:
                    self._soft._write_multipliers()

    def _load(self, res: IpoptResult) -> None:
        """Ipopt's answer into the model: its values, and its multipliers into the suffixes.

        Inside :meth:`exclusive` (an episode's solves) the multipliers wait until it ends:
        nothing there reads the suffixes, and writing them took 0.4 s a solve with 80
        slots (a Pyomo map entry per row and variable). The model then holds those of
        its last solve, as after a single one.
        """
        held = self._exclusive or (self._hard is not None and self._hard._exclusive)
        load_into_model(self.model, self.nlp, res, multipliers=not held)
        self._unwritten = (self.nlp, res) if held else None

    def _write_multipliers(self) -> None:
        """The multipliers :meth:`_load` held back, if the NLP they are of is the model's."""
        if self._unwritten is not None and self._unwritten[0] is self.nlp:
            load_into_model(self.model, self.nlp, self._unwritten[1], values=False)
        self._unwritten = None

    def _inside(self) -> tuple[str, ...]:
        """The PVs that x(t0) lies inside (gauge below 1)."""
        return tuple(pv.name for pv in self.data.pvs if pv.gauge(self.x0[:3]) < 1.0)

