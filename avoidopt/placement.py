"""Putting the scene's PVs into a compiled model's slots (:mod:`avoidopt.ocp.slots`).

A new active set takes free slots (parameters only); a type running out of them rebuilds
with room to spare. Free slots are parked out of every plan's way, and kept there: the
reach at each new state, and each plan, must keep clear of them, else they are parked
again behind the aircraft, or, failing that, the model is built with no free slot.
:class:`~avoidopt.compiled.CompiledProblem` is a :class:`SlotPlacement`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from avoidopt import ocp
from avoidopt.ocp.culling import near_misses
from avoidopt.ocp.slots import GROWTH, PARK_CLEAR_M, Slots, slot_type
from avoidopt.shapes import CanonicalPV


class SlotPlacement:
    """The slot-placing part of a compiled problem (its attributes are the problem's)."""

    _parked_at: bytes | None = None  # the position the free slots were last parked at

    def _types_of(self, pvs: tuple) -> dict[str, str]:
        """The slot type of every PV placed so far, ``pvs`` among them, by name."""
        for pv in pvs:
            if pv.name not in self._types:
                self._types[pv.name] = slot_type(pv)
        return self._types

    def _place(self, pvs: tuple, reason: str) -> None:
        """Put ``pvs`` in the model: into its slots if they fit, else a rebuild with room."""
        if self.slots is not None and self.culling.corridor_m is not None:
            placed = self.slots.place(pvs, self._types_of(pvs), self._need(pvs))
            if placed is not None:
                self._occupy(placed, tuple(pvs))
                return
        self._build(pvs, reason, GROWTH)

    def _occupy(self, placed: Slots, pvs: tuple) -> None:
        """Make ``placed`` (the same slots, another assignment of ``pvs``) the model's.

        Only the slots whose PV changed are written (parameters: no rebuild).
        """
        assert self.slots is not None and placed.types == self.slots.types
        model_pvs = placed.model_pvs(pvs)
        for k, pv in enumerate(model_pvs):
            if placed.held[k] != self.slots.held[k]:
                ocp.set_pv(self.model, pv)
        self.slots = placed
        self.changes["placements"] += 1
        self.data = replace(self.data, pvs=pvs)
        self._slot_pvs = model_pvs

    def _follow(self, held: tuple[str | None, ...]) -> bool:
        """Hold the scene's PVs in the slots as ``held`` names them (another process's).

        Only where the slots are the same (count and type of each) and every name is a
        PV of this scene of its slot's type; the PVs the model held and ``held`` does not
        are left out as the active set leaves PVs out (checked against the plan after a
        solve, with a distance bound of 0). Returns whether the model now holds ``held``.
        """
        if self.slots is None or tuple(held) == self.slots.held:
            return self.slots is not None
        by_name = {pv.name: pv for pv in self.scene_pvs}
        names = [n for n in held if n is not None]
        if (len(held) != len(self.slots.held) or len(set(names)) != len(names)
                or any(n not in by_name for n in names)):
            return False
        pvs = tuple(by_name[n] for n in names)
        types = self._types_of(pvs)
        need = self._need(pvs) or {}
        if any(n is not None and (types[n] != t or self.slots.first(k) > need.get(n, 0))
               for k, (n, t) in enumerate(zip(held, self.slots.types, strict=True))):
            return False
        before = self.data.pvs
        self._occupy(replace(self.slots, held=tuple(held)), pvs)
        left = tuple((pv, 0.0) for pv in before if pv.name not in names)
        c = self.culling
        self.culling = replace(
            c, kept=pvs,
            dropped=left + tuple((pv, d) for pv, d in c.dropped if pv.name not in names),
            outside_corridor=(c.outside_corridor | {pv.name for pv, _ in left}) - set(names))
        return True

    def _write_pv(self, pv: CanonicalPV) -> None:
        """Write ``pv``'s numbers into the model (into its slot, with slots)."""
        if self.slots is None:
            ocp.set_pv(self.model, pv)
            return
        ocp.set_pv(self.model, replace(pv, name=self.slots.slot_of(pv.name)))

    def _park_clear(self) -> None:
        """Keep the whole reach of x(t0) clear of the parked slots (:mod:`~avoidopt.ocp.slots`).

        At each new state: if a parked PV is within the reach plus the clearance and
        :data:`~avoidopt.ocp.slots.PARK_CLEAR_M`, the slots are parked behind x(t0).
        """
        if self.slots is not None and self.slots.parked and not self.slots.park_clear(
                self.x0[:3], self.reach_m, self.tightening.clearance_m):
            self._repark(float(self.x0[4]), "no room to park a free slot out of reach")

    def _park_held(self, x: np.ndarray, t_s: np.ndarray) -> bool:
        """Whether a plan (node states, SI; node times, s) kept clear of the parked slots.

        Its nodes, chords and terminal ray must keep the clearance plus
        :data:`~avoidopt.ocp.slots.PARK_CLEAR_M` from every parked PV. If not, the slots
        are parked behind x(t0) as seen from the plan's end heading (the terminal ray then
        leads away from them), or the model is built with no free slot; False: solve again.
        """
        if self.slots is None or not self.slots.parked:
            return True
        parked = tuple((pv, 0.0) for pv in self.slots.parked_pvs())
        if not near_misses(parked, x, t_s, self.tightening.clearance_m + PARK_CLEAR_M):
            return True
        self._repark(float(x[-1, 4]), "a plan near a parked slot", again=True)
        return False

    def _repark(self, heading_rad: float, reason: str, again: bool = False) -> None:
        """Park the free slots behind x(t0) at ``heading_rad`` (parameters only).

        Where the reach is not clear of them there either, or (``again``) where they were
        parked at this state before, the model is built with no free slot.
        """
        assert self.slots is not None
        here = self.x0[:3].tobytes()
        moved = self.slots.repark(self.x0[:3], heading_rad)
        if (again and self._parked_at == here) or not moved.park_clear(
                self.x0[:3], self.reach_m, self.tightening.clearance_m):
            self._build(self.data.pvs, reason)  # growth 1: every slot holds a PV
            return
        self._parked_at = here
        self.slots = moved
        for pv in moved.parked_pvs():
            ocp.set_pv(self.model, pv)
        self._slot_pvs = moved.model_pvs(self.data.pvs)
