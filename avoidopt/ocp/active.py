"""The active set: of the PVs in reach, those near what the aircraft will plausibly fly.

In a city every building is in reach (the reachable ball is kilometres wide) but a plan
passes near a handful, and each PV in the model costs polar coordinates at every node and
chord. With more than ``culling.active_above`` PVs in reach, the model holds the PVs
within ``culling.corridor_m`` plus the clearance of the reference (the pilot's input
held) or of the last plan (the *corridor*), and those already in it. The others are left
out as culled PVs are, and on the same terms: after every solve that does not reach its
time limit, its nodes, chords and terminal ray are checked against each of them
(:func:`~avoidopt.ocp.culling.near_misses`, a lower bound on the distance, so nothing near
is missed), and those it comes within the clearance of join the model for another round,
until the plan comes near none.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from avoidopt.ocp.culling import Culling, near_misses


def corridor(culling: Culling, paths: list[np.ndarray], t_s: np.ndarray, clearance_m: float,
             corridor_m: float, active_above: int, always: frozenset[str], p0: np.ndarray,
             ) -> Culling:
    """Keep of ``culling.kept`` the PVs near ``paths``, with ``always``; leave out the rest.

    Args:
        culling: The PVs in reach and the others.
        paths: State trajectories (N + 1, 6), SI, the plan will plausibly be near (their
            terminal rays too), at the node times ``t_s`` (s from when the PVs are placed).
        t_s: Node times (N + 1,), s.
        clearance_m: The clearance the model keeps (m).
        corridor_m: The corridor's width beyond the clearance (m).
        active_above: Number of PVs in reach up to which all stay in the model.
        always: Names kept regardless (the PVs in the model now, those a plan came near).
        p0: Initial position (3,), m, for the distance bounds recorded.
    """
    if len(culling.kept) <= active_above:
        return culling
    near = _near(tuple(pv for pv in culling.kept if pv.name not in always), paths, t_s,
                 clearance_m + corridor_m)
    inside = tuple(pv for pv in culling.kept if pv.name in always or pv.name in near)
    left = [pv for pv in culling.kept if pv.name not in always and pv.name not in near]
    tf_s = float(t_s[-1] - t_s[0])
    # recorded: the bounding ball's lower bound on the distance from p0 over the horizon
    bound = (np.linalg.norm(np.array([pv.center for pv in left]).reshape(-1, 3) - p0, axis=1)
             - np.array([pv.radius_m for pv in left])
             - np.array([np.linalg.norm(pv.velocity) for pv in left]) * tf_s)
    outside = tuple((pv, max(0.0, float(b))) for pv, b in zip(left, bound, strict=True))
    return replace(culling, kept=inside, dropped=culling.dropped + outside,
                   corridor_m=corridor_m,
                   outside_corridor=frozenset(pv.name for pv, _ in outside))


CARRY_M = 200.0
"""A PV in the model stays in the active set, from one state to the next, while the
reference or the last plan passes within the clearance plus this (m) of it."""


def carried(culling: Culling, names: frozenset[str], paths: list[np.ndarray],
            t_s: np.ndarray, clearance_m: float, carry_m: float = CARRY_M) -> frozenset[str]:
    """Of the PVs ``names`` in reach (``culling.kept``), those ``paths`` pass near.

    Near: within ``clearance_m + carry_m`` (:func:`near_misses`). The PVs a plan came near
    stay in the model while it still matters, without a round to add them back each
    cycle; the ones it has left behind give their slots up.
    """
    return _near(tuple(pv for pv in culling.kept if pv.name in names), paths, t_s,
                 clearance_m + carry_m)


def _near(pvs: tuple, paths: list[np.ndarray], t_s: np.ndarray, limit_m: float
          ) -> frozenset[str]:
    """Names of ``pvs`` some path's nodes, chords or terminal ray come within ``limit_m`` of."""
    candidates = tuple((pv, 0.0) for pv in pvs)
    near: set[str] = set()
    for x in paths:
        near.update(near_misses(candidates, x, t_s, limit_m))
    return frozenset(near)
