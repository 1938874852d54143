"""Culling: keep only the PVs the aircraft can reach within the horizon.

Over the horizon the aircraft stays inside the ball of radius ``R = 1.05 V_max t_f`` (plus a
margin) about its initial position (the 5 % covers the integrator's overshoot between
nodes). A PV whose distance lower bound exceeds ``R`` (plus its own travel, for a moving
PV) cannot meet any node and is left out of the model. The terminal ray, which extends
for ever, is checked against the left-out PVs after each solve (:func:`ray_hits`); a PV it
enters goes back into the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidopt.shapes import CanonicalPV, ray_min_gauge

REACH_FACTOR = 1.05
"""Safety factor on V_max t_f for the reachable ball."""


@dataclass(frozen=True)
class Culling:
    """Which PVs are in the model.

    Attributes:
        reach_m: Radius of the reachable ball about the initial position (m).
        kept: PVs in the model.
        dropped: ``(pv, distance_lower_bound_m)`` for each PV left out.
        ray_added: Names of PVs put back because a terminal ray entered them.
    """

    reach_m: float
    kept: tuple[CanonicalPV, ...]
    dropped: tuple[tuple[CanonicalPV, float], ...]
    ray_added: tuple[str, ...] = ()

    def to_record(self) -> dict:
        """JSON form for ``result.json``."""
        return {
            "reach_m": self.reach_m,
            "kept": [pv.name for pv in self.kept],
            "dropped": [{"name": pv.name, "kind": pv.kind, "center": pv.center.tolist(),
                         "distance_lower_bound_m": d,
                         "reason": "beyond the reachable ball and not on the terminal ray"}
                        for pv, d in self.dropped],
            "ray_added": list(self.ray_added),
        }


def reach_radius_m(V_max_mps: float, tf_s: float, margin_m: float = 0.0) -> float:
    """Radius (m) of a ball that holds every position reachable within ``tf_s``."""
    return REACH_FACTOR * V_max_mps * tf_s + margin_m


def cull(pvs: tuple[CanonicalPV, ...], p0: np.ndarray, reach_m: float, tf_s: float,
         always: frozenset[str] = frozenset()) -> Culling:
    """Split PVs into those that may meet a node within the horizon and the rest.

    Args:
        pvs: All PVs of the scene.
        p0: Initial position (3,), m.
        reach_m: Radius of the reachable ball, m.
        tf_s: Horizon (s), for the travel of moving PVs.
        always: Names kept regardless (for example PVs a terminal ray entered).
    """
    if not pvs:
        return Culling(reach_m, (), ())
    p0 = np.asarray(p0, float)
    centers = np.array([pv.center for pv in pvs])
    radii = np.array([pv.radius_m for pv in pvs])
    travel = np.array([np.linalg.norm(pv.velocity) for pv in pvs]) * tf_s
    # vectorised bounding-ball test first; the gauge bound only for what it leaves
    ball = np.linalg.norm(centers - p0, axis=1) - radii - travel
    kept, dropped = [], []
    for pv, b, tr in zip(pvs, ball, travel, strict=True):
        if pv.name in always or b <= reach_m:
            bound = b if pv.name in always else float(pv.distance_lower_bound_m(p0) - tr)
            if pv.name in always or bound <= reach_m:
                kept.append(pv)
                continue
            dropped.append((pv, bound))
        else:
            dropped.append((pv, float(b)))
    return Culling(reach_m, tuple(kept), tuple(dropped))


def ray_hits(dropped: tuple[tuple[CanonicalPV, float], ...], p_N: np.ndarray, v_N: np.ndarray,
             t_N_s: float, tol: float = 1e-6) -> list[str]:
    """Names of left-out PVs that the terminal ray ``p_N + s v_N`` (s >= 0) enters."""
    if not dropped:
        return []
    hits = []
    p_N = np.asarray(p_N, float)
    for pv, _ in dropped:
        w = np.asarray(v_N, float) - pv.velocity  # relative velocity
        c = pv.center + t_N_s * pv.velocity
        d = c - p_N
        ww = float(w @ w)
        s = max(0.0, float(d @ w) / ww) if ww > 0 else 0.0
        miss = float(np.linalg.norm(p_N + s * w - c))  # distance from centre to the ray
        if miss > pv.radius_m:
            continue
        if ray_min_gauge(pv, p_N - c, w / max(np.sqrt(ww), 1e-12), horizon=1e7) < 1.0 + tol:
            hits.append(pv.name)
    return hits
