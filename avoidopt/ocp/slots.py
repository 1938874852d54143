"""Slots: a model built for PVs by shape type, so that a new active set needs no rebuild.

The active set (:mod:`avoidopt.ocp.active`) changes as the aircraft flies on. A model whose
PVs are its components by name would be rebuilt and recompiled at every change (at 61 PVs,
1.75 s of Pyomo and 4.8 s of compile). Instead, when the active set is in force, the model
is built for *slots*: slot ``k`` (named ``slot<k>`` in the model) has a *type*, what the
NLP's structure holds of a PV (:func:`~avoidopt.ocp.data.pv_structure`: its atoms' norms and
rows, where its polar map is exactly zero, whether it is round), and the PV's numbers
(centre, velocity, ``G``, ``H``, Lipschitz constant, norm floor) are parameters. A PV of
that type moves into a free slot by writing them: no rebuild and, the structure key being
the slots' types, no compile.

A slot no PV holds is *parked*: it holds a copy of a PV of its type placed
:data:`PARK_M` behind the aircraft and as far below the ground (:func:`park_point`). A
bounded PV there is out of every plan's way (nodes stay above the ground, and the terminal
ray, whose flight-path angle is bounded well away from -90 deg, passes tens of kilometres
from it); so is an infinite vertical cylinder, a column standing behind the aircraft (right
under it, it would be the column the aircraft flies in). It is checked, not assumed: at
each new state the whole reach must keep :data:`PARK_CLEAR_M` beyond the clearance from
every parked PV, and so must each plan's nodes, chords and terminal ray, else the slots
are parked again behind the plan (:meth:`Slots.repark`). A parked slot is no PV of the
scene: it keeps no plan safe and is never reported; every PV of the scene is in a slot, or
checked against the plan after the solve (:func:`~avoidopt.ocp.culling.near_misses`), and
the certificate checks them all.

The slots grow, with a rebuild, only when a type runs out: to half again what it needs
(:data:`GROWTH`), so that the next few PVs of that type fit.

A slot has rows from its *first row* on (:mod:`avoidopt.ocp.reach`): a PV laid out in a
slot gets :data:`~avoidopt.ocp.reach.LOOKAHEAD_NODES` before its own first row, rounded
down to a multiple of :data:`~avoidopt.ocp.reach.TIER_NODES`. A PV fits a slot of its
type whose first row is at or before its own; closing in, it moves to one that is earlier
(the spares of a type sit one tier before its PVs').
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from avoidopt.ocp.data import pv_structure
from avoidopt.ocp.reach import LOOKAHEAD_NODES, TIER_NODES, tier
from avoidopt.shapes import CanonicalPV

PARK_M = 50_000.0
"""How far (m) behind the aircraft, and below the ground, a parked slot's PV is put."""
PARK_CLEAR_M = 1_000.0
"""How much farther (m) than the clearance every node of the reach, and every node, chord
and terminal ray of a plan, must keep from a parked slot's PV."""


def park_point(p0: np.ndarray, heading_rad: float) -> np.ndarray:
    """Where parked PVs are centred (3,), m: behind the aircraft and below the ground.

    :data:`PARK_M` behind ``p0`` (the aircraft's position, m, flying at ``heading_rad``)
    and :data:`PARK_M` below the ground.
    """
    return np.array([float(p0[0]) - PARK_M * np.cos(heading_rad),
                     float(p0[1]) - PARK_M * np.sin(heading_rad), -PARK_M])

GROWTH = 1.5
"""A type that runs out of slots gets ``ceil(GROWTH * needed)`` at the rebuild."""


def slot_type(pv: CanonicalPV) -> str:
    """The type of slot that can hold ``pv`` (its structure, as a canonical JSON string)."""
    return json.dumps(pv_structure(pv), sort_keys=True)


def _firsts(types: list[str], held: list[str | None], need: dict[str, int]) -> tuple[int, ...]:
    """First rows of laid-out slots: a PV's, less the lookahead, tiered; a spare's a tier less.

    A PV's slot starts :data:`LOOKAHEAD_NODES` before its own first row. The spares of a
    type go with its PVs in order of first row, earliest first: room for those PVs to move
    to once they close in by a tier more.
    """
    out = [0 if n is None else tier(max(0, need[n] - LOOKAHEAD_NODES)) for n in held]
    for t in dict.fromkeys(types):
        ks = [k for k, tk in enumerate(types) if tk == t]
        own = sorted(out[k] for k in ks if held[k] is not None)
        spares = [k for k in ks if held[k] is None]
        for k, f in zip(spares, own, strict=False):
            out[k] = tier(max(0, f - TIER_NODES))
    return tuple(out)


def slot_name(k: int) -> str:
    """The model's name for slot ``k``."""
    return f"slot{k}"


@dataclass(frozen=True)
class Slots:
    """A model's slots: the type of each and the PV it holds.

    Attributes:
        types: The type of each slot (:func:`slot_type`).
        held: The name of the PV each slot holds, None where parked.
        exemplars: A PV of each type, parked in the slots of that type no PV holds.
        park_m: Where a parked PV's centre is (3,), m (:func:`park_point`).
    """

    types: tuple[str, ...]
    held: tuple[str | None, ...]
    exemplars: dict[str, CanonicalPV]
    park_m: np.ndarray
    firsts: tuple[int, ...] = ()
    """The first node with rows of each slot (empty: node 0 for all)."""

    def first(self, k: int) -> int:
        """Slot ``k``'s first node with rows."""
        return self.firsts[k] if self.firsts else 0

    @classmethod
    def layout(cls, pvs: tuple[CanonicalPV, ...], types: dict[str, str], p0: np.ndarray,
               growth: float = 1.0, need: dict[str, int] | None = None,
               heading_rad: float = 0.0) -> Slots:
        """Slots for ``pvs`` (``types``: each PV's type by name), ``growth`` times as many.

        ``p0`` (3,), m, and ``heading_rad``: the aircraft's position and heading, behind
        which parked PVs are placed (:func:`park_point`).
        ``need``: each PV's first row (:func:`~avoidopt.ocp.reach.first_rows`); None:
        every slot has every row.

        The slots of one type are together, types in order of first appearance, each
        type's PVs in their order: the same PVs give the same layout.
        """
        order = list(dict.fromkeys(types[pv.name] for pv in pvs))
        count = Counter(types[pv.name] for pv in pvs)
        held: list[str | None] = []
        slot_types: list[str] = []
        for t in order:
            names = [pv.name for pv in pvs if types[pv.name] == t]
            room = max(count[t], math.ceil(growth * count[t]))
            held += names + [None] * (room - len(names))
            slot_types += [t] * room
        exemplars = {t: next(pv for pv in pvs if types[pv.name] == t) for t in order}
        park = park_point(p0, heading_rad)
        firsts = () if need is None else _firsts(slot_types, held, need)
        return cls(tuple(slot_types), tuple(held), exemplars, park, firsts)

    def place(self, pvs: tuple[CanonicalPV, ...], types: dict[str, str],
              need: dict[str, int] | None = None) -> Slots | None:
        """The slots holding exactly ``pvs``, with as few moves as can be; None if they do not fit.

        A PV already in a slot stays there while the slot's first row is at or before its
        own (``need``; None: node 0); the others take the free slot of their type with the
        latest first row that is; a slot whose PV is not among ``pvs`` is parked.
        """
        def own(name: str) -> int:
            return 0 if need is None else need[name]

        wanted = {pv.name for pv in pvs}
        held: list[str | None] = [n if n in wanted and self.first(k) <= own(n) else None
                                  for k, n in enumerate(self.held)]
        there = {n for n in held if n is not None}
        for pv in pvs:
            if pv.name in there:
                continue
            t = types[pv.name]
            fits = [k for k, (tk, n) in enumerate(zip(self.types, held, strict=True))
                    if tk == t and n is None and self.first(k) <= own(pv.name)]
            if not fits:
                return None
            held[max(fits, key=self.first)] = pv.name  # the latest first row: fewest rows
        return replace(self, held=tuple(held))

    def fit(self, need: dict[str, int] | None) -> bool:
        """Whether every PV held is in a slot whose first row is at or before its own.

        ``need`` None: every PV needs every row (a slot with later rows does not fit).
        """
        return all(n is None or self.first(k) <= (0 if need is None else need[n])
                   for k, n in enumerate(self.held))

    def model_pvs(self, pvs: tuple[CanonicalPV, ...]) -> tuple[CanonicalPV, ...]:
        """The PVs the model's slots hold, named ``slot<k>``: ``pvs`` and the parked ones."""
        by_name = {pv.name: pv for pv in pvs}
        out = []
        for k, (t, name) in enumerate(zip(self.types, self.held, strict=True)):
            if name is None:
                out.append(self._parked(k, t))
            else:
                out.append(replace(by_name[name], name=slot_name(k)))
        return tuple(out)

    def parked_pvs(self) -> tuple[CanonicalPV, ...]:
        """The PVs of the parked slots, as the model holds them (named ``slot<k>``)."""
        return tuple(self._parked(k, t)
                     for k, (t, n) in enumerate(zip(self.types, self.held, strict=True))
                     if n is None)

    def _parked(self, k: int, t: str) -> CanonicalPV:
        """Slot ``k``'s PV when parked: its type's exemplar at :attr:`park_m`, at rest."""
        return replace(self.exemplars[t], name=slot_name(k), center=self.park_m,
                       velocity=np.zeros(3))

    def park_clear(self, p0: np.ndarray, reach_m: float, clearance_m: float) -> bool:
        """Whether the reach is clear of every parked PV.

        Every point within ``reach_m`` of ``p0`` (m) must keep :data:`PARK_CLEAR_M`
        beyond ``clearance_m`` from it: the gauge's bound ``(g - 1) / L`` on the distance.
        """
        need = clearance_m + PARK_CLEAR_M + reach_m
        return all((pv.gauge(np.asarray(p0, float)) - 1.0) / pv.lipschitz > need
                   for pv in self.parked_pvs())

    def repark(self, p0: np.ndarray, heading_rad: float) -> Slots:
        """The same slots, parked behind ``p0`` (m) at ``heading_rad`` (:func:`park_point`)."""
        return replace(self, park_m=park_point(p0, heading_rad))

    def slot_of(self, name: str) -> str:
        """The model's name of the slot holding PV ``name``."""
        return slot_name(self.held.index(name))

    def names(self, values: dict[str, object] | None) -> dict[str, object] | None:
        """``values`` by slot, by the names of the PVs held (parked slots left out)."""
        if values is None:
            return None
        return {n: values[slot_name(k)] for k, n in enumerate(self.held)
                if n is not None and slot_name(k) in values}

    @property
    def parked(self) -> int:
        """Number of slots no PV holds."""
        return sum(n is None for n in self.held)

    def digest(self) -> str:
        """A short fingerprint of which PV each slot holds.

        With the structure key: what a solve's point belongs to.
        """
        return hashlib.sha1(json.dumps(self.held).encode()).hexdigest()[:12]
