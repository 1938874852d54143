"""Closed-form geometry the verifier's parts use: q-norms, norm balls, segment distances.

Written here from the definitions; nothing comes from ``avoidopt.shapes`` or the optimiser.
"""

from __future__ import annotations

import numpy as np


def norm_q(x: np.ndarray, q: float) -> np.ndarray:
    """``||x||_q`` along the last axis, for any order ``q >= 1`` (inf included).

    Scaled by the largest entry first: numpy's own sum of powers overflows to inf for a
    large order (a p = 3000 ball's gauge 30 m outside it came out inf, with a warning).
    """
    x = np.abs(np.asarray(x, float))
    if q in (1.0, 2.0) or np.isinf(q):
        return np.linalg.norm(x, ord=q, axis=-1)
    top = x.max(axis=-1, keepdims=True)
    scale = np.where(top > 0.0, top, 1.0)
    return top[..., 0] * np.sum((x / scale) ** q, axis=-1) ** (1.0 / q)


_CUBE = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                  if (i, j, k) != (0, 0, 0)], float)
DIRECTIONS = _CUBE / np.linalg.norm(_CUBE, axis=1)[:, None]
"""26 unit directions (to a cube's faces, edges and corners) along which exits are found."""
EXIT_MAX_M = 1e7
"""An exit farther than this (m) along a direction (an unbounded region) gives no bound."""


def atom_radius(q: float, inverse: np.ndarray) -> float:
    """Radius (m) of the set ``||M d||_q <= 1`` about 0, ``inverse`` = ``M^-1`` (3 x 3).

    The largest ``|M^-1 s|`` over the unit q-ball: at its vertices for q = 1 (the columns)
    and q = inf (the eight corners of the cube), ``||M^-1||_2`` for q = 2 (all exact, as a
    box's or a ball's own radius); otherwise ``||M^-1||_2`` times the unit q-ball's largest
    Euclidean norm (1 below 2, ``3^(1/2 - 1/q)`` above).
    """
    if q == 1.0:
        return float(np.linalg.norm(inverse, axis=0).max())
    if q == np.inf:
        corners = np.array([(i, j, k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return float(np.linalg.norm(corners @ inverse.T, axis=1).max())
    size = 1.0 if q <= 2 else 3.0 ** (0.5 - 1.0 / q)
    return float(np.linalg.norm(inverse, 2)) * size


GAP_ROUNDING = 1e-7
"""A segment-to-segment distance's allowance for rounding, as a share of the coordinates'
size (m per m). Near parallel, the meeting point is ill-conditioned: the error is at
most about ``L min(eps / theta, theta)``, ``L sqrt(eps)`` at worst (1.3e-8 of the size
in a sweep over angles 1e-12-1e-2 rad and lengths 10 m-1000 km); 1e-7 is 8 times that,
1 mm on a 10 km segment."""


def segment_gap(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                 ) -> np.ndarray:
    """Distance (m) from each segment ``[p0_k, p1_k]`` (n, 3) to the segment ``[q0, q1]``.

    The least ``|p0 + s e - (q0 + t f)|`` over ``s, t`` in [0, 1]: a convex quadratic on a
    square, least at its stationary point or on an edge. The smallest of the four edges'
    minima (one variable fixed at 0 or 1, the other clamped) and of the clamped
    stationary point (feasible, so never below the minimum) is the minimum, parallel
    segments and points (either one) included, with no test on a determinant.
    """
    p0, p1 = np.atleast_2d(np.asarray(p0, float)), np.atleast_2d(np.asarray(p1, float))
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    e, f, w = p1 - p0, q1 - q0, p0 - q0
    ee, ef, ff = np.einsum("ij,ij->i", e, e), e @ f, float(f @ f)
    ew, fw = np.einsum("ij,ij->i", e, w), w @ f

    def gap(s: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.linalg.norm(w + s[:, None] * e - t[:, None] * f, axis=1)

    def clamp(num: np.ndarray, den: np.ndarray | float) -> np.ndarray:
        den = np.broadcast_to(np.asarray(den, float), np.shape(num))
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 0.0, np.clip(num / np.where(den > 0, den, 1.0), 0.0, 1.0), 0.0)

    zero, one = np.zeros(len(p0)), np.ones(len(p0))
    det = ee * ff - ef * ef
    s_in = clamp(ef * fw - ew * ff, det)
    best = gap(s_in, clamp(ef * s_in + fw, ff))
    for s_fix in (zero, one):  # s fixed: t = (f.(w + s e)) / ff, clamped
        best = np.minimum(best, gap(s_fix, clamp(fw + s_fix * ef, ff)))
    for t_fix in (zero, one):  # t fixed: s = (e.(t f - w)) / ee, clamped
        best = np.minimum(best, gap(clamp(t_fix * ef - ew, ee), t_fix))
    return best
