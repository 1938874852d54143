"""Exact Euclidean distances between a convex PV and points, segments and half-lines.

Each distance is a small second-order-cone program, solved with cvxpy (Clarabel):

    min  ||d - (a + lam e)||_2   s.t.  d in the region (offsets from its reference point),
                                       0 <= lam <= 1 (a segment) or lam >= 0 (a half-line).

The segments of a whole plan are one program (the terms are independent, so the minimum of
their sum is every term at its own minimum), and that program is compiled once per region
structure and number of segments: the region's matrices and the segments are cvxpy
parameters (DPP), so every PV of the same kind and every chord reuse it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from avoidopt.verify.regions import Region


@dataclass
class _Program:
    problem: cp.Problem
    a: cp.Parameter
    e: cp.Parameter
    params: list[tuple]
    d: cp.Variable
    lam: cp.Variable


_PROGRAMS: dict[tuple, _Program] = {}


def _program(region: Region, n: int, half_line: bool) -> _Program:
    key = (region.signature(), n, half_line)
    if key in _PROGRAMS:
        return _PROGRAMS[key]
    d = cp.Variable((n, 3))
    lam = cp.Variable(n)
    a = cp.Parameter((n, 3))
    e = cp.Parameter((n, 3))
    cons = [lam >= 0] + ([] if half_line else [lam <= 1])
    params: list[tuple] = []
    for part in region.parts:  # each part its own constraints and parameters
        rows, held = part.conic(d, n)
        cons += rows
        params.append(held)
    point = a + cp.multiply(e, cp.reshape(lam, (n, 1), order="C") @ np.ones((1, 3)))
    prob = cp.Problem(cp.Minimize(cp.sum(cp.norm(d - point, 2, axis=1))), cons)
    _PROGRAMS[key] = _Program(prob, a, e, params, d, lam)
    return _PROGRAMS[key]


CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
"""Clarabel's tolerances, 100 times its defaults. The program minimises the sum of the
segments' distances, so at the defaults one distance of a 51-segment program 660 m away
came out 1.5 mm apart from one process to another (the same data, another
canonicalisation order), more than the 0.1 mm the certificate is reproduced to."""

INSIDE_CHECK_M = 1e-6
"""Segments whose conic distance is this small (m) are searched for their depth inside."""


def _deepest(region: Region, a: np.ndarray, e: np.ndarray, lam: np.ndarray,
             half_line: bool, iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Largest depth bound along each segment ``a + s e`` (m; <= 0: not inside) and its s.

    The search runs over s in [0, 1] (a segment) or [0, s_q + 2 R / |e|] (a half-line:
    past the conic solver's closest point s_q, the region's span R ends the inside part).
    """
    hi = np.ones(len(a))
    if half_line:
        span = (2.0 * region.radius_m if np.isfinite(region.radius_m) else 1e7)
        hi = lam + span / np.maximum(np.linalg.norm(e, axis=1), 1e-12)
    lo = np.zeros(len(a))

    def f(s: np.ndarray) -> np.ndarray:
        return region.depth_bound(a + s[:, None] * e)

    phi = (np.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):
        right = f1 < f2
        lo = np.where(right, x1, lo)
        hi = np.where(right, hi, x2)
        x1n = np.where(right, x2, hi - phi * (hi - lo))
        x2n = np.where(right, lo + phi * (hi - lo), x1)
        fn = f(np.where(right, x2n, x1n))
        f1, f2 = np.where(right, f2, fn), np.where(right, fn, f1)
        x1, x2 = x1n, x2n
    cand = np.stack([x1, x2, lam, np.zeros(len(a))])
    vals = np.stack([f1, f2, f(lam), f(np.zeros(len(a)))])
    k = np.argmax(vals, axis=0)
    return vals[k, np.arange(len(a))], cand[k, np.arange(len(a))]


@dataclass(frozen=True)
class Distances:
    """Per segment: the distance (m, negative: depth inside) and where it is attained.

    Attributes:
        distance_m: (n,) distances; below zero a lower bound on the depth inside.
        lam: (n,) position along each segment (0 at its start) of the closest point.
        solved: Whether the conic solver reported an optimal solution.
    """

    distance_m: np.ndarray
    lam: np.ndarray
    solved: bool


def distances(region: Region, a: np.ndarray, e: np.ndarray, half_line: bool = False
              ) -> Distances:
    """Distances from the region to the segments ``a_k + lam e_k`` (offsets, m).

    ``lam`` in [0, 1], or lam >= 0 for half-lines (``half_line``); ``e = 0`` is a point.
    """
    a = np.atleast_2d(np.asarray(a, float))
    e = np.atleast_2d(np.asarray(e, float))
    n = len(a)
    try:
        prog = _program(region, n, half_line)
    except (ZeroDivisionError, OverflowError, ValueError):  # see below
        return Distances(np.full(n, np.nan), np.zeros(n), False)
    prog.a.value, prog.e.value = a, e
    for held, part in zip(prog.params, region.parts, strict=True):
        part.fill(held, n)
    try:
        prog.problem.solve(solver=cp.CLARABEL, **CLARABEL_OPTIONS)
        solved = prog.problem.status == cp.OPTIMAL
    except (cp.error.SolverError, ZeroDivisionError, OverflowError, ValueError):
        # (a p-norm of very large order breaks cvxpy's power-cone expansion): the caller
        # falls back to a sound lower bound and says the distance is not exact
        solved = False
    if not solved:
        return Distances(np.full(n, np.nan), np.zeros(n), False)
    lam = np.clip(np.asarray(prog.lam.value, float), 0.0, None if half_line else 1.0)
    q = a + lam[:, None] * e
    dist = np.linalg.norm(np.asarray(prog.d.value) - q, axis=1)
    # touching or inside: the distance says nothing of depth. The deepest point along the
    # segment (its part inside, for a half-line) by an upper bound on the depth, concave on
    # the region and unimodal along a line (golden-section search)
    touch = dist <= INSIDE_CHECK_M
    if touch.any():
        deep, at = _deepest(region, a[touch], e[touch], lam[touch], half_line)
        inside = deep > 0.0
        dist[touch] = np.where(inside, -deep, dist[touch])
        lam[touch] = np.where(inside, at, lam[touch])
    # to the micrometre: the conic solver's last digits differ between the first solve of
    # a compiled program and later ones, and a record must not
    return Distances(np.round(dist, 6), np.round(lam, 9), True)
