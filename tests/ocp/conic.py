"""The tests' own small cvxpy programs over a verifier region or a polar map.

Each program is built once per region (or per polar map ``G``) with its data as cvxpy
parameters (DPP), so the many points a test asks about re-solve it instead of compiling
a new problem each time. The programs are the tests' own: none is the optimiser's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cvxpy as cp
import numpy as np

from avoidopt.verify.regions import Region

_BUILT: dict[tuple[str, int], tuple[object, Any]] = {}


def _once(what: str, owner: object, build: Callable[[], Any]) -> Any:
    """The program ``what`` of ``owner``, built by ``build`` on first use."""
    key = (what, id(owner))
    hit = _BUILT.get(key)
    if hit is None or hit[0] is not owner:  # (an id can be reused once its owner is gone)
        hit = (owner, build())
        _BUILT[key] = hit
    return hit[1]


def inside(region: Region, d: cp.Variable) -> list:
    """cvxpy constraints: the offset ``d`` from the region's reference point is in it."""
    return [c for part in region.parts for c in part.constraints(d)]


def direction(region: Region, p: np.ndarray) -> np.ndarray:
    """Unit vector from the closest point of the region to ``p`` (outside it)."""
    def build():
        d, target = cp.Variable(3), cp.Parameter(3)
        return cp.Problem(cp.Minimize(cp.norm(d - target)), inside(region, d)), d, target
    prob, d, target = _once("direction", region, build)
    target.value = np.asarray(p, float) - region.ref
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    v = p - (region.ref + d.value)
    return v / np.linalg.norm(v)


def support(region: Region, y: np.ndarray, c: np.ndarray) -> float:
    """sup { y.(p - c) : p in the region } (the verifier's own set)."""
    def build():
        d, yp = cp.Variable(3), cp.Parameter(3)
        return cp.Problem(cp.Maximize(yp @ d), inside(region, d)), yp
    prob, yp = _once("support", region, build)
    yp.value = np.asarray(y, float)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return float(prob.value) + float(y @ (region.ref - c))


def _polar_coordinates(G: np.ndarray, blocks, n_t: int, cons: Callable) -> tuple:
    """Variables ``(w, t)`` of the model's polar parameterisation and its constraints."""
    w = cp.Variable(G.shape[1])
    t = cp.Variable(max(n_t, 1), nonneg=True)
    rows = [cp.sum(t) <= 1] + cons(w)
    for b in blocks:  # as the block declares itself: lower bounds and its norm terms
        blk = w[b.start:b.start + b.size]
        lower = b.lower()
        bounded = np.flatnonzero(np.isfinite(lower))
        if bounded.size:
            rows.append(blk[bounded] >= lower[bounded])
        scale = sum(term.weight * cp.norm(blk if term.L is None else term.L @ blk, term.q)
                    for term in b.terms())
        rows.append(scale <= (t[b.atom] if n_t else 1.0))
    return w, t, rows


def nearest_polar(G: np.ndarray, blocks, n_t: int, y: np.ndarray) -> tuple:
    """Polar coordinates ``(w, t)`` with ``G w`` nearest ``y`` (relative to ``|y|``)."""
    def build():
        scale, target = cp.Parameter(nonneg=True), cp.Parameter(G.shape[0])
        w, t, rows = _polar_coordinates(G, blocks, n_t, lambda w: [])
        objective = cp.norm(scale * (G @ w) - target) + 1e-9 * cp.norm(w)
        return cp.Problem(cp.Minimize(objective), rows), w, t, scale, target
    prob, w, t, scale, target = _once("nearest", G, build)
    s = 1.0 / float(np.linalg.norm(y))
    scale.value, target.value = s, s * np.asarray(y, float)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
    return np.asarray(w.value), np.asarray(t.value)


def exact_polar(G: np.ndarray, blocks, n_t: int, y: np.ndarray) -> tuple:
    """Least-norm polar coordinates ``(w, t)`` with ``G w = y``."""
    def build():
        target = cp.Parameter(G.shape[0])
        w, t, rows = _polar_coordinates(G, blocks, n_t, lambda w: [G @ w == target])
        return cp.Problem(cp.Minimize(cp.norm(w)), rows), w, t, target
    prob, w, t, target = _once("exact", G, build)
    target.value = np.asarray(y, float)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
    return np.asarray(w.value), np.asarray(t.value)
