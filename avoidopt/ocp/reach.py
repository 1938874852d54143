"""Rows only where they can bind: the first node of each PV that the aircraft can come near.

Node ``i`` lies within ``R(t_i) = REACH_FACTOR V_max t_i`` of the initial position ``p_0``
(:data:`~avoidopt.ocp.culling.REACH_FACTOR`, the culling's own reach, per node), and so
does the chord from node ``i - 1`` (a convex combination of two points of the ball). A PV
whose distance from ``p_0`` is at least ``d`` (a lower bound: its bounding ball or gauge)
and which moves at ``|v|`` is then farther than

    d - R(t) - |v| t

from every node and chord up to time ``t``. Node ``i``'s dual ``y_i`` keeps node ``i`` and
the chord to node ``i + 1`` out; while ``d - R(t_(i+1)) - |v| t_(i+1)`` exceeds the
clearance (plus :data:`PAD_M`), neither can come near, and the pair needs no dual and no
rows. The first node that may is the PV's *first row* (:func:`first_rows`); the terminal ray
keeps its dual for every PV.

That bound is the culling's and, like it, checked on every plan after the solve
(:func:`reach_holds`): a plan whose nodes leave the ball would make the bound unsound, and
the model is built again with every row. The certificate checks every pair regardless.
"""

from __future__ import annotations

import numpy as np

from avoidopt.ocp.culling import REACH_FACTOR
from avoidopt.shapes import CanonicalPV

PAD_M = 1.0
"""Slack (m) beyond the clearance before a pair is left without rows."""

TIER_NODES = 5
"""A slot's first row is a multiple of this (:mod:`avoidopt.ocp.slots`)."""

LOOKAHEAD_NODES = 10
"""A slot laid out for a PV starts this many nodes before the PV's own first row (then
tiered), so that the PV keeps it while the aircraft closes in by that many nodes (its
first row comes at most one node earlier per node flown). Measured on the
manhattan-midtown low pass, cold NLP cache, 2026-12-24 (late evening, after the AMD
ordering and no rounds after a time limit): 0 gave 5 rebuilds in the episode, cycle p95
3.16 s, max 3.40 s; 10 gave 1 rebuild, p95 1.24 s, max 2.94 s (every cycle late both
ways: no solve converged in its 1.2 s). Single solve 22.5 s, 174 iterations, 17,654
variables (0) against 17.8 s, 120 iterations, 22,554 variables (10). The morning's
measurement, before those two changes, had favoured 0 (18 against 25 late cycles)."""


def first_rows(pvs: tuple[CanonicalPV, ...], p0: np.ndarray, speed_max_mps: float,
               dt_s: float, N: int, clearance_m: float) -> dict[str, int]:
    """The first node with rows of each PV (by name), from ``p0`` (m) at the model's t0.

    ``speed_max_mps``: the largest airspeed bound of the envelope in force; the PVs are
    where they are at t0 (centre and velocity).
    """
    out: dict[str, int] = {}
    if not pvs:
        return out
    t_next = np.minimum(np.arange(1, N + 2), N) * dt_s  # node i's dual reaches node i + 1
    reach = REACH_FACTOR * speed_max_mps * t_next
    for pv in pvs:
        d = float(pv.distance_lower_bound_m(np.asarray(p0, float)))
        speed = float(np.linalg.norm(pv.velocity))
        near = d - reach - speed * t_next <= clearance_m + PAD_M
        out[pv.name] = int(np.argmax(near)) if near.any() else N
    return out


def tier(first: int) -> int:
    """``first`` rounded down to a multiple of :data:`TIER_NODES`."""
    return (int(first) // TIER_NODES) * TIER_NODES


def reach_holds(x: np.ndarray, p0: np.ndarray, speed_max_mps: float, dt_s: float,
                tol_m: float = 1e-6) -> bool:
    """Whether every node of a plan (states (N + 1, 6)) lies within the reach of its time."""
    p = np.asarray(x, float)[:, :3]
    t = np.arange(len(p)) * dt_s
    return bool(np.all(np.linalg.norm(p - np.asarray(p0, float), axis=1)
                       <= REACH_FACTOR * speed_max_mps * t + tol_m))
