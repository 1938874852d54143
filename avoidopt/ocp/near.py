"""Rows near the path: node and chord rows only for the (node, PV) pairs a plan comes near.

With ``culling.rows_near_m`` set, a solve gives PV ``j`` rows at node ``i`` (the dual
``y_ij``, its node row, its chord row to node ``i + 1`` and its polar rows) only where the
path it starts from, or the reference, comes within the clearance plus ``rows_near_m`` of
the PV at node ``i`` or on the chord from it, and at :data:`ROW_WIDEN` nodes either side.
"Within" is judged by a lower bound on the distance (:func:`pair_bounds`), so no pair
nearer than that is left out. Elsewhere the pair's polar coordinates are fixed at 0 and
every row that holds them is freed (bounds at -inf and +inf): Ipopt takes fixed variables
out of its problem, and a free row with no free variable costs it a slack. The compiled
NLP is the same: no rebuild, no compile, and the same library for every pattern.

After the solve every pair without rows is checked against the plan
(:func:`unheld_pairs`): where its node or its chord may lie within the clearance of the
PV (the same lower bound, then a golden-section search of the PV's gauge along the
chord), the pair gets rows, with its neighbours, and the problem is solved again (a
round). A plan is returned only when every pair without rows keeps the clearance by that
bound. The terminal ray keeps its rows for every PV, and the certificate checks every
pair regardless, as it does everything.

Measured on 2026-12-25 (``docs/2026-12-25-rows-near.md``): the ridge's first solve, 27
iterations, 2.9 s -> 22 iterations, 1.1 s (0.42 s through the C front end); the district's,
120 iterations, 10.4 s -> 39, 2.8 s; the same minima.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from avoidopt.ocp import readout
from avoidopt.ocp.culling import Culling, _segments_reach
from avoidopt.shapes import CanonicalPV

ROW_WIDEN = 2
"""Nodes on either side of a near pair that get rows too: the plan moves from its start."""

PAIR_VARIABLES = ("y_w", "y_t")
"""The variables of a (node, PV) pair: its dual's polar coordinates and atom scales."""

TOL_M = 1e-6
"""Slack (m) on the check of a pair without rows."""


def pair_bounds(pv: CanonicalPV, p: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """A lower bound (m) on the distance from ``pv`` to node ``i`` and to chord ``i``.

    ``p``: node positions (N + 1, 3), m; ``t_s``: their scene times (s), where a moving PV
    is. Entry ``i`` bounds node ``i`` and the chord to node ``i + 1`` (entry N: node N).
    At a node, the larger of the bounding ball's ``|p - c| - R`` and the gauge's
    ``(gauge - 1) / L``; on a chord, the smaller of its ends' less half its length in the
    PV's frame (the distance is 1-Lipschitz: every point of it is within half the length
    of an end).
    """
    rel = np.asarray(p, float) - np.outer(np.asarray(t_s, float), pv.velocity)
    node = np.linalg.norm(rel - pv.center, axis=1) - pv.radius_m
    if np.isfinite(pv.lipschitz) and pv.lipschitz > 0.0:
        node = np.maximum(node, (pv.gauge(rel) - 1.0) / pv.lipschitz)
    half = 0.5 * np.linalg.norm(np.diff(rel, axis=0), axis=1)
    chord = np.minimum(node[:-1], node[1:]) - half
    return np.r_[np.minimum(node[:-1], chord), node[-1]]


def widen(near: np.ndarray, nodes: int = ROW_WIDEN) -> np.ndarray:
    """``near`` (booleans by node) with ``nodes`` more on either side of each True."""
    out = near.copy()
    for s in range(1, nodes + 1):
        out[s:] |= near[:-s]
        out[:-s] |= near[s:]
    return out


def near_pairs(pvs: tuple[CanonicalPV, ...], paths: list[np.ndarray], t_s: np.ndarray,
               limit_m: float) -> dict[str, np.ndarray]:
    """By PV name, the nodes (booleans, N + 1) some path may come within ``limit_m`` of.

    By :func:`pair_bounds`, widened by :data:`ROW_WIDEN`. ``paths``: node positions
    (N + 1, 3) of each path, m.
    """
    out = {}
    for pv in pvs:
        near = np.zeros(len(t_s), bool)
        for p in paths:
            near |= pair_bounds(pv, p, t_s) <= limit_m
        out[pv.name] = widen(near)
    return out


def unheld_pairs(pvs: tuple[CanonicalPV, ...], held: dict[str, np.ndarray], p: np.ndarray,
                 t_s: np.ndarray, clearance_m: float) -> dict[str, np.ndarray]:
    """By PV name, the nodes without rows that the plan ``p`` (N + 1, 3) may come near.

    Near: its node or chord within ``clearance_m`` (+ :data:`TOL_M`) of the PV. First
    :func:`pair_bounds`; a pair it cannot clear is searched along its chord by the PV's
    gauge (the culling's golden-section search, a lower bound ``(gauge - 1) / L`` on the
    distance), and its node by the same bound.
    """
    limit = clearance_m + TOL_M
    out: dict[str, np.ndarray] = {}
    for pv in pvs:
        rows = held.get(pv.name)
        if rows is None or rows.all():
            continue
        open_ = ~rows & (pair_bounds(pv, p, t_s) <= limit)
        if not open_.any():
            continue
        rel = np.asarray(p, float) - np.outer(np.asarray(t_s, float), pv.velocity) - pv.center
        hit = np.zeros_like(open_)
        for i in np.flatnonzero(open_).tolist():
            j = min(i + 1, len(rel) - 1)  # node i and the chord from it (node N: itself)
            hit[i] = _segments_reach(pv, rel[i:i + 1], rel[j:j + 1],
                                     1.0 + limit * pv.lipschitz)
        if hit.any():
            out[pv.name] = hit
    return out


@dataclass
class PairLayout:
    """Where the pairs of a compiled NLP are: variables and rows by (node, model PV name).

    ``variables[(i, j)]``: positions of the pair's polar variables in the NLP's order;
    ``rows[(i, j)]``: the rows that hold any of them (from the Jacobian's pattern: every
    row a pair's variables enter, whatever its kind).
    """

    variables: dict[tuple[int, str], np.ndarray]
    rows: dict[tuple[int, str], np.ndarray]

    @classmethod
    def of(cls, nlp) -> PairLayout:
        """The layout of ``nlp`` (its variables' Pyomo components and indices)."""
        owner = np.full(nlp.n, -1)
        keys: list[tuple[int, str]] = []
        index: dict[tuple[int, str], int] = {}
        for n, v in enumerate(nlp.variables):
            if v.parent_component().local_name in PAIR_VARIABLES:
                key = (int(v.index()[0]), str(v.index()[1]))
                owner[n] = index.setdefault(key, len(keys))
                if owner[n] == len(keys):
                    keys.append(key)
        rows, cols = np.asarray(nlp.jac_rows), np.asarray(nlp.jac_cols)
        mine = owner[cols] >= 0
        pair_rows = np.unique(np.column_stack([owner[cols[mine]], rows[mine]]), axis=0)
        variables = {k: np.flatnonzero(owner == n) for n, k in enumerate(keys)}
        by_pair: dict[tuple[int, str], list[int]] = {k: [] for k in keys}
        for n, r in pair_rows.tolist():
            by_pair[keys[n]].append(r)
        return cls(variables, {k: np.array(v, int) for k, v in by_pair.items()})

    def without(self, held: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Variables to fix at 0 and rows to free for the pairs not ``held``.

        ``held``: by model PV name, booleans by node; a pair of a PV not in it has rows.
        """
        fixed, free = [], []
        for (i, j), idx in self.variables.items():
            rows = held.get(j)
            if rows is not None and not rows[i]:
                fixed.append(idx)
                free.append(self.rows[(i, j)])
        if not fixed:
            return np.zeros(0, int), np.zeros(0, int)
        return np.concatenate(fixed), np.unique(np.concatenate(free))


LAYOUTS_KEPT = 8
"""Pair layouts kept, by NLP (:func:`layout`)."""
_LAYOUTS: dict[int, tuple[object, PairLayout]] = {}


def layout(nlp) -> PairLayout:
    """:meth:`PairLayout.of` ``nlp``, found once per NLP."""
    hit = _LAYOUTS.get(id(nlp))
    if hit is not None and hit[0] is nlp:
        return hit[1]
    out = PairLayout.of(nlp)
    if len(_LAYOUTS) >= LAYOUTS_KEPT:  # the oldest NLP's goes (an episode uses one or two)
        del _LAYOUTS[next(iter(_LAYOUTS))]
    _LAYOUTS[id(nlp)] = (nlp, out)
    return out


def held_for(problem: Any, forced: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """With ``culling.rows_near_m``, by model PV name the nodes that get rows this solve.

    Those the model's start (as initialised) or the reference comes near
    (:func:`near_pairs`), and ``forced``. None: every pair has rows.
    """
    near_m = problem.scenario.culling.rows_near_m
    if near_m is None or problem.soft:  # the least penetration: every row (its plan goes
        return None  # into PVs, and every pair it passes would ask for a round)
    pvs = tuple(pv for pv in problem.model_data.pvs if pv.name in problem.model.J_dual)
    if not pvs:
        return None
    start, _, _ = readout.trajectory(problem.model)
    held = near_pairs(pvs, [start[:, :3], problem.x_ref[:, :3]], problem.scene.t_s,
                      problem.tightening.clearance_m + near_m)
    for j, nodes in forced.items():
        if j in held:
            held[j] = held[j] | nodes
    return held


def solved_in(problem: Any, x: np.ndarray) -> dict[str, np.ndarray] | None:
    """With ``culling.rows_near_m``, the pairs a point ``x`` of the problem's NLP had rows for.

    A pair without rows has every polar coordinate at exactly 0; one with rows cannot (its
    rows ask for a separating dual). None without ``rows_near_m``.
    """
    if problem.scenario.culling.rows_near_m is None or problem.soft:
        return None
    held: dict[str, np.ndarray] = {}
    for (i, j), idx in layout(problem.nlp).variables.items():
        held.setdefault(j, np.ones(problem.scene.N + 1, bool))[i] = bool(np.any(x[idx] != 0.0))
    return held


def missed_there(problem: Any, x_nlp: np.ndarray, x: np.ndarray) -> bool:
    """Whether a point ``x_nlp`` of the NLP solved elsewhere came near a pair without rows.

    Its plan's states are ``x``; its pairs by :func:`solved_in`. False without
    ``culling.rows_near_m``.
    """
    held = solved_in(problem, x_nlp)
    return bool(held) and bool(missed_by(problem, x, held))


def missed_by(problem: Any, x: np.ndarray, held: dict[str, np.ndarray]
              ) -> dict[str, np.ndarray]:
    """The pairs without rows that the plan ``x`` (states) may come within the clearance of."""
    pvs = tuple(pv for pv in problem.model_data.pvs if pv.name in held)
    return unheld_pairs(pvs, held, x[:, :3], problem.scene.t_s,
                        problem.tightening.clearance_m)


class Rounds:
    """One hard solve's pairs: which have rows, and the rounds a plan near others asks for.

    :meth:`start` after each guess is applied; :meth:`missed` after each solve (True:
    solve again); :meth:`recorded` for the solution's culling. Nothing without
    ``culling.rows_near_m``.
    """

    def __init__(self, problem: Any):
        self.problem = problem
        self.forced: dict[str, np.ndarray] = {}  # pairs a plan came near: rows from now on
        self.rounds = 0
        self.held: dict[str, np.ndarray] | None = None
        self._nlp = problem.nlp

    def start(self) -> dict[str, np.ndarray | None]:
        """:func:`~avoidopt.nlp.ipopt.solve_nlp`'s ``fixed`` and ``free`` for this solve."""
        if self.problem.nlp is not self._nlp:  # built again: other slots, other pairs
            self.forced, self._nlp = {}, self.problem.nlp
        self.held = held_for(self.problem, self.forced)
        if not self.held:
            return {"fixed": None, "free": None}
        fixed, free = layout(self.problem.nlp).without(self.held)
        return {"fixed": fixed, "free": free}

    def missed(self, x: np.ndarray) -> bool:
        """Whether the plan ``x`` came near pairs without rows; if so they get rows."""
        found = missed_by(self.problem, x, self.held) if self.held else {}
        for j, nodes in found.items():  # rows for them and their neighbours
            self.forced[j] = self.forced.get(j, np.zeros_like(nodes)) | widen(nodes)
        self.rounds += bool(found)
        return bool(found)

    def recorded(self, culling: Culling) -> Culling:
        """``culling`` with :attr:`~avoidopt.ocp.culling.Culling.pairs` of this solve."""
        if not self.held:
            return culling
        held = self.held
        pairs = layout(self.problem.nlp).variables
        return replace(culling, pairs={
            "held": sum(j not in held or bool(held[j][i]) for i, j in pairs),
            "pairs": len(pairs), "rounds": self.rounds})
