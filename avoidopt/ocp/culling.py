"""Culling: keep only the PVs the aircraft can reach within the horizon.

Over the horizon the aircraft stays inside the ball of radius ``R = 1.05 V_max t_f`` about
its initial position, ``V_max`` the largest airspeed bound of the envelope in force (an
overspeed start widens it; the 5 % covers the overshoot between nodes). A PV farther than
``R`` plus the clearance (plus its own travel, for a moving PV) is left out of the model,
and so is a PV at rest whose highest point lies the clearance or more below the altitude
floor of the plan (the lowest altitude bound of any node, when the terminal flight-path
angle may not be negative: chords and the terminal ray then stay above the floor too;
in a city, every building below the floor). That is a guess, not a proof: after every
solve the plan's nodes, the chords between them
and its terminal ray are checked against every left-out PV (:func:`near_misses`), and a PV
any of them comes within the clearance of goes back into the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidopt.shapes import CanonicalPV, ray_min_gauge

REACH_FACTOR = 1.05
"""Safety factor on V_max t_f for the reachable ball."""


@dataclass(frozen=True)
class Balls:
    """The bounding balls of a tuple of PVs as arrays: what the vectorised tests read.

    Attributes:
        centers: Centres (n, 3), m.
        velocities: Velocities (n, 3), m/s.
        radii: Bounding radii (n,), m (inf: unbounded).
        highest: Highest altitude of each at rest (n,), m.
        moving: Whether each moves (n,).
    """

    centers: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    highest: np.ndarray
    moving: np.ndarray


_LAST_BALLS: list = [None, None]  # the last tuple asked for (held, so its id is its own)


def balls(pvs: tuple[CanonicalPV, ...]) -> Balls:
    """The bounding balls of ``pvs``; the last tuple's are kept (a scene's, cycle after cycle)."""
    if _LAST_BALLS[0] is pvs:
        return _LAST_BALLS[1]
    out = Balls(np.array([pv.center for pv in pvs], float).reshape(-1, 3),
                np.array([pv.velocity for pv in pvs], float).reshape(-1, 3),
                np.array([pv.radius_m for pv in pvs], float),
                np.array([pv.highest_m for pv in pvs], float),
                np.array([pv.is_moving for pv in pvs], bool))
    _LAST_BALLS[:] = [pvs, out]
    return out


@dataclass(frozen=True)
class Culling:
    """Which PVs are in the model.

    Attributes:
        reach_m: Radius of the reachable ball about the initial position (m).
        kept: PVs in the model.
        dropped: ``(pv, distance_lower_bound_m)`` for each PV left out.
        added: Names of PVs put back because a plan came within the clearance of them.
        rounds: The names each round of a solve added, in order (``added`` by round).
        corridor_m: The active set's corridor width (m), if one was used
            (:mod:`avoidopt.ocp.active`).
        outside_corridor: Names of the dropped PVs in reach, left out of the active set.
        slots: The model's slots (:mod:`avoidopt.ocp.slots`), None for a model of PVs by
            name; ``parked`` of them held no PV.
        pairs: With ``culling.rows_near_m`` (:mod:`avoidopt.ocp.near`): ``held``, the
            (node, PV) pairs the last solve gave rows, of ``pairs``; ``rounds``, the
            solves again for a pair the plan came near. None without.
    """

    reach_m: float
    kept: tuple[CanonicalPV, ...]
    dropped: tuple[tuple[CanonicalPV, float], ...]
    added: tuple[str, ...] = ()
    rounds: tuple[tuple[str, ...], ...] = ()
    corridor_m: float | None = None
    outside_corridor: frozenset[str] = frozenset()
    slots: int | None = None
    parked: int = 0
    pairs: dict | None = None

    def reason(self, name: str) -> str:
        """Why the dropped PV ``name`` is safe to leave out."""
        return CORRIDOR_REASON if name in self.outside_corridor else CULLED_REASON

    def to_record(self) -> dict:
        """JSON form for ``result.json``."""
        return {
            "reach_m": self.reach_m,
            "kept": [pv.name for pv in self.kept],
            "dropped": [{"name": pv.name, "kind": pv.kind, "center": pv.center.tolist(),
                         "distance_lower_bound_m": d, "reason": self.reason(pv.name)}
                        for pv, d in self.dropped],
            "added": list(self.added),
            "rounds": [list(r) for r in self.rounds],
            "corridor_m": self.corridor_m,
            "slots": None if self.slots is None else {"count": self.slots, "parked": self.parked},
            "pairs": self.pairs,
        }


CULLED_REASON = ("beyond the reachable ball or below the altitude floor; the plan's nodes, "
                 "chords and terminal ray checked farther than the clearance from it")
"""Why a PV left out of the model is safe to leave out."""

CORRIDOR_REASON = ("in reach but outside the corridor about the reference and the last plan; "
                   "the plan's nodes, chords and terminal ray checked farther than the "
                   "clearance from it")
"""Why a PV in reach left out of the active set (:mod:`avoidopt.ocp.active`) is safe to
leave out."""


def reach_radius_m(V_max_mps: float, tf_s: float, margin_m: float = 0.0) -> float:
    """Radius (m) of a ball that holds every position reachable within ``tf_s``.

    ``margin_m`` is added: the culling margin and the clearance kept from every PV.
    """
    return REACH_FACTOR * V_max_mps * tf_s + margin_m


def cull(pvs: tuple[CanonicalPV, ...], p0: np.ndarray, reach_m: float, tf_s: float,
         always: frozenset[str] = frozenset(), ceiling_m: float = -np.inf) -> Culling:
    """Split PVs into those that may meet a node within the horizon and the rest.

    Args:
        pvs: All PVs of the scene.
        p0: Initial position (3,), m.
        reach_m: Radius of the reachable ball, m.
        tf_s: Horizon (s), for the travel of moving PVs.
        always: Names kept regardless (for example PVs a terminal ray entered).
        ceiling_m: PVs at rest whose highest point is at or below this altitude (m: the
            plan's altitude floor less the clearance) are left out.
    """
    if not pvs:
        return Culling(reach_m, (), ())
    p0 = np.asarray(p0, float)
    b = balls(pvs)
    keep = np.array([pv.name in always for pv in pvs], bool) if always else np.zeros(len(pvs), bool)
    low = ~keep & ~b.moving & (b.highest <= ceiling_m)
    travel = np.linalg.norm(b.velocities, axis=1) * tf_s
    to_center = np.linalg.norm(b.centers - p0, axis=1) - travel
    ball = to_center - b.radii
    # the bounding ball first; the gauge bound only where it could tell more: the true
    # distance is at most the centre's, so a PV whose centre is within reach is kept
    bound = ball.copy()
    for k in np.flatnonzero(~keep & ~low & (ball <= reach_m) & (to_center > reach_m)).tolist():
        bound[k] = float(pvs[k].distance_lower_bound_m(p0)) - travel[k]
    kept = keep | (~low & (bound <= reach_m))
    gap = p0[2] - b.highest  # recorded like the others: a lower bound on the distance from p0
    dropped = tuple((pvs[k], float(gap[k] if low[k] else bound[k]))
                    for k in np.flatnonzero(~kept).tolist())
    return Culling(reach_m, tuple(pvs[k] for k in np.flatnonzero(kept).tolist()), dropped)


def _segment_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (m) from the origin to each segment ``[a_k, b_k]`` (rows)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    lam = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + lam[:, None] * d, axis=1)


def _convex_floor(lo: np.ndarray, x1: np.ndarray, x2: np.ndarray, hi: np.ndarray,
                  glo: np.ndarray, g1: np.ndarray, g2: np.ndarray, ghi: np.ndarray
                  ) -> np.ndarray:
    """A lower bound on a convex function over ``[lo, hi]`` from four of its values.

    The values are at ``lo < x1 < x2 < hi``, elementwise; the bound is -inf where two
    points are too close to tell. Outside the interval of a secant, a convex function
    lies above the secant: on ``[lo, x1]`` and ``[x2, hi]`` above that of ``x1, x2``; on
    ``[x1, x2]`` above those of ``lo, x1`` and of ``x2, hi``, whose larger is least at an
    end or where they cross.
    """
    w0, w1, w2 = x1 - lo, x2 - x1, hi - x2
    ok = (w0 > 1e-12) & (w1 > 1e-12) & (w2 > 1e-12)
    s0 = (g1 - glo) / np.where(ok, w0, 1.0)
    s1 = (g2 - g1) / np.where(ok, w1, 1.0)
    s2 = (ghi - g2) / np.where(ok, w2, 1.0)
    outer = np.minimum(np.minimum(g1, g1 - s1 * w0), np.minimum(g2, g2 + s1 * w2))

    def upper(x: np.ndarray) -> np.ndarray:  # the larger of the two outer secants at x
        return np.maximum(g1 + s0 * (x - x1), g2 + s2 * (x - x2))

    cross = np.clip(x1 + (g2 - g1 - s2 * w1) / np.where(s0 != s2, s0 - s2, 1.0), x1, x2)
    inner = np.minimum(np.minimum(upper(x1), upper(x2)), upper(cross))
    return np.where(ok, np.minimum(outer, inner), -np.inf)


def _segments_reach(pv: CanonicalPV, a: np.ndarray, b: np.ndarray, gauge_max: float,
                    iterations: int = 80) -> bool:
    """Whether the gauge comes down to ``gauge_max`` on some segment ``c + [a_k, b_k]``.

    ``a``, ``b`` are offsets from the centre. The gauge is convex along a segment:
    golden-section search on every segment at once, ended as soon as a point has gauge
    ``<= gauge_max`` (yes) or every segment's :func:`_convex_floor` lies above it (no).
    A segment still open after ``iterations`` is judged by the least gauge found on it.
    """
    phi = (np.sqrt(5.0) - 1.0) / 2.0
    a = np.asarray(a, float)
    d = np.asarray(b, float) - a

    def g(lam: np.ndarray) -> np.ndarray:
        return pv.gauge(pv.center + a + lam[:, None] * d)

    lo, hi = np.zeros(len(a)), np.ones(len(a))
    glo, ghi = g(lo), g(hi)
    x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
    g1, g2 = g(x1), g(x2)
    above = gauge_max * (1.0 + 1e-12) + 1e-12  # a floor above this rules the segment out
    for _ in range(iterations):
        if min(glo.min(), ghi.min(), g1.min(), g2.min()) <= gauge_max:
            return True
        open_ = _convex_floor(lo, x1, x2, hi, glo, g1, g2, ghi) <= above
        if not open_.any():
            return False
        a, d = a[open_], d[open_]
        lo, x1, x2, hi = lo[open_], x1[open_], x2[open_], hi[open_]
        glo, g1, g2, ghi = glo[open_], g1[open_], g2[open_], ghi[open_]
        left = g1 <= g2  # the least point lies in [lo, x2], else in [x1, hi]
        lo, glo = np.where(left, lo, x1), np.where(left, glo, g1)
        hi, ghi = np.where(left, x2, hi), np.where(left, g2, ghi)
        x1n = np.where(left, hi - phi * (hi - lo), x2)
        x2n = np.where(left, x1, lo + phi * (hi - lo))
        gn = g(np.where(left, x1n, x2n))
        g1, g2 = np.where(left, gn, g2), np.where(left, g1, gn)
        x1, x2 = x1n, x2n
    return bool(min(g1.min(), g2.min()) <= gauge_max)


def _ball_candidates(pvs: list[CanonicalPV], p: np.ndarray, t: np.ndarray, v_N: np.ndarray,
                     limit: float) -> list[CanonicalPV]:
    """The PVs whose bounding ball some chord or the terminal ray comes within ``limit`` of.

    All PVs at once (a 10,000-PV scene in milliseconds); the others cannot be near.
    """
    C = np.array([pv.center for pv in pvs])
    W = np.array([pv.velocity for pv in pvs])
    R = np.array([pv.radius_m for pv in pvs])
    rel = p[:, None, :] - (C[None] + t[:, None, None] * W[None])  # node x PV x 3
    a, b = rel[:-1], rel[1:]
    d = b - a
    dd = np.einsum("kmi,kmi->km", d, d)
    lam = np.clip(-np.einsum("kmi,kmi->km", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    chord = np.linalg.norm(a + lam[..., None] * d, axis=2).min(axis=0)
    w = v_N[None] - W
    ww = np.einsum("mi,mi->m", w, w)
    s = np.where(ww > 0, np.maximum(0.0, -np.einsum("mi,mi->m", rel[-1], w)
                                    / np.where(ww > 0, ww, 1.0)), 0.0)
    ray = np.linalg.norm(rel[-1] + s[:, None] * w, axis=1)
    near = (np.minimum(chord, ray) - R <= limit) | ~np.isfinite(R)
    return [pv for pv, n in zip(pvs, near.tolist(), strict=True) if n]


def near_misses(dropped: tuple[tuple[CanonicalPV, float], ...], x: np.ndarray, t_s: np.ndarray,
                clearance_m: float, tol_m: float = 1e-6) -> list[str]:
    """Names of left-out PVs that a plan's nodes, chords or terminal ray come near.

    A PV is near when its distance from some node, some chord between consecutive nodes or
    the terminal ray (``p_N + s (v_N - v_pv)``, s >= 0, in the PV's frame when it moves)
    may be less than ``clearance_m`` + ``tol_m``: a cheap bounding-ball test first, then the
    gauge bound ``(gauge - 1) / L`` on the distance (a lower bound, so nothing near is
    missed).

    Args:
        dropped: The PVs left out, with their distance bounds.
        x: The plan's states (N + 1, 6), SI units.
        t_s: Node times (N + 1,) on the scene's clock, s (where moving PVs are).
        clearance_m: The clearance the model keeps (m).
        tol_m: Slack (m) on the comparison.
    """
    if not dropped:
        return []
    x = np.asarray(x, float)
    t = np.asarray(t_s, float)
    p = x[:, :3]
    g, c, V = x[-1, 3], x[-1, 4], x[-1, 5]
    v_N = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    limit = clearance_m + tol_m
    # PVs at rest wholly below the plan: every node, chord (convex combinations of nodes)
    # and, when it does not descend, the terminal ray lies at least the gap above them
    floor = float(p[:, 2].min()) if v_N[2] >= 0.0 else -np.inf
    candidates = [pv for pv, _ in dropped if pv.is_moving or floor - pv.highest_m <= limit]
    hits = []
    for pv in _ball_candidates(candidates, p, t, v_N, limit) if candidates else []:
        rel = p - (pv.center + t[:, None] * pv.velocity)  # offsets in the PV's frame
        near = _segment_distance(rel[:-1], rel[1:]) - pv.radius_m <= limit
        # the gauge bound (gauge - 1) / L on the distance, at most the limit somewhere
        if np.any(near) and _segments_reach(pv, rel[:-1][near], rel[1:][near],
                                            1.0 + limit * pv.lipschitz):
            hits.append(pv.name)
            continue
        w = v_N - pv.velocity
        ww = float(w @ w)
        s = max(0.0, -float(rel[-1] @ w) / ww) if ww > 0 else 0.0
        if float(np.linalg.norm(rel[-1] + s * w)) - pv.radius_m > limit:
            continue  # the ray passes the bounding ball
        gmin = ray_min_gauge(pv, rel[-1], w / max(np.sqrt(ww), 1e-12), horizon=1e7)
        if (gmin - 1.0) / pv.lipschitz <= limit:
            hits.append(pv.name)
    return hits
