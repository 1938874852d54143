"""The verifier's own gauge of recorded PVs (numpy and a scalar search; no optimiser code).

A record stores each PV's canonical atoms (``{"norm": ..., "H": ...}`` about ``center``);
the gauge of an offset ``d`` is the largest atom gauge, ``||H d||_q`` for a norm atom and
``max(0, max_r (H d)_r)`` for a halfspace block, each its part's
(:mod:`avoidopt.verify.parts`). Certificates, the continuous check and the
figures use it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.verify.geometry import norm_q
from avoidopt.verify.parts import from_atom

__all__ = ["GAUGE_TOL", "atom_gauge", "norm_q", "pv_gauge", "ray_min_gauge"]

GAUGE_TOL = 1e-6
"""Allowed shortfall of a gauge below 1 (Ipopt's constraint tolerance and bound relaxation)."""


def atom_gauge(atom: dict[str, Any], d: np.ndarray) -> np.ndarray:
    """Gauge of offsets ``d`` (..., 3) for one record atom (its part's own gauge).

    Raises:
        ValueError: An atom no part reads (:func:`~avoidopt.verify.parts.from_atom`).
    """
    return from_atom(atom).gauge(d)


def pv_gauge(pv: dict[str, Any], p: np.ndarray, t_s: np.ndarray | float = 0.0) -> np.ndarray:
    """Gauge of positions ``p`` (..., 3) against a recorded PV at times ``t_s``."""
    c = np.asarray(pv["center"], float)
    v = np.asarray(pv.get("velocity", [0.0, 0.0, 0.0]), float)
    t = np.asarray(t_s, float)[..., None]
    d = np.asarray(p, float) - (c + t * v)
    return np.max([atom_gauge(a, d) for a in pv["atoms"]], axis=0)


REFINE_ROUNDS = 7
"""Rounds of 65-point grids refining the ray's minimum (each narrows the bracket 32-fold)."""
RAY_HORIZON_MAX_S = 1e12
"""Farthest the ray is followed (s): beyond it a gauge still falling is taken as it is there."""


def ray_min_gauge(pv: dict[str, Any], p: np.ndarray, v: np.ndarray, t0_s: float = 0.0,
                  horizon_s: float = 3600.0) -> float:
    """Smallest gauge along the whole ray ``p + s v`` (s >= 0) relative to the (moving) PV.

    The gauge along a ray is convex in ``s`` for a fixed PV and for a PV moving at constant
    velocity (the relative offset is affine in ``s``): a geometric grid brackets the
    minimum and finer grids refine it (:data:`REFINE_ROUNDS`). While the smallest value is the
    last, the minimum lies farther: the grid is stretched a thousandfold (up to
    :data:`RAY_HORIZON_MAX_S`), so a PV far down the ray is not missed.
    """
    c = np.asarray(pv["center"], float) + t0_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    w = np.asarray(v, float) - np.asarray(pv.get("velocity", [0, 0, 0]), float)
    fixed = {**pv, "center": c.tolist(), "velocity": [0.0, 0.0, 0.0]}
    p = np.asarray(p, float)
    while True:
        grid = np.concatenate([[0.0], np.geomspace(1e-6 * horizon_s, horizon_s, 400)])
        vals = pv_gauge(fixed, p + grid[:, None] * w)
        k = int(np.argmin(vals))
        if k < len(grid) - 1 or horizon_s >= RAY_HORIZON_MAX_S:
            break
        horizon_s *= 1e3
    best = float(vals[k])
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    # convex along the ray: the bracket of the smallest of 65 points holds the minimum;
    # each round narrows it 32-fold (all points of a round in one evaluation)
    for _ in range(REFINE_ROUNDS):
        s = np.linspace(lo, hi, 65)
        vals = pv_gauge(fixed, p + s[:, None] * w)
        k = int(np.argmin(vals))
        best = min(best, float(vals[k]))
        lo, hi = s[max(k - 1, 0)], s[min(k + 1, len(s) - 1)]
    return best
