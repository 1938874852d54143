"""Support function and polar-set problems of canonical PVs, solved numerically with SciPy.

These are the small convex programs behind Lemma 2 and Proposition 1 of the paper:

* ``support(pv, y) = sup { y^T d : d in C }`` (the support function of C, in m),
* ``polar_max(pv, d, v) = max { d^T y : y in C°, v^T y >= 0 }`` (equal to the gauge of ``d``
  when ``v`` is omitted, and to the smallest gauge along the ray ``d + beta v`` otherwise),
  a SciPy computation that notebook 02 uses to show Lemma 2; the NLP does not use it. The
  NLP's own polar constraints are tested in ``tests/ocp/test_polar.py``.
"""

from __future__ import annotations

import numpy as np

from avoidopt.shapes.atoms import PolarBlock
from avoidopt.shapes.canonical import CanonicalPV

_BIG_M = 1e7  # box (m) that keeps the lifted support problems bounded


def polar_blocks(pv: CanonicalPV) -> tuple[list[PolarBlock], np.ndarray]:
    """The polar blocks of a PV's atoms and the matrix ``G`` (3 x n) with ``y = G w``."""
    blocks: list[PolarBlock] = []
    start = 0
    for k, atom in enumerate(pv.atoms):
        blocks.append(atom.polar_block(k, start))
        start += blocks[-1].size
    G = np.hstack([b.columns(a.H) for b, a in zip(blocks, pv.atoms, strict=True)])
    return blocks, G


def support(pv: CanonicalPV, y: np.ndarray) -> float:
    """Support function of the PV about its centre, ``sup { y^T d : d in C }`` (inf: unbounded)."""
    # SciPy on first use: reading a scenario imports none of it
    from scipy.optimize import linprog, minimize

    y = np.asarray(y, dtype=float).reshape(3)
    atoms = pv.atoms
    if len(atoms) == 1 and atoms[0].H.shape[0] == 3:
        H = atoms[0].H
        if abs(np.linalg.det(H)) > 1e-12 * np.linalg.norm(H) ** 3:
            # sup { y.d : gamma(H d) <= 1 } is the block's norm of the w with H^T w = y
            w = np.linalg.solve(H.T, y)
            block = atoms[0].polar_block(0, 0)
            if not block.nonneg:
                return block.scale(w)
            if block.size == len(w):  # a halfspace block: bounded only for w >= 0
                return block.scale(w) if np.all(w >= 0) else float("inf")
            return block.scale(np.concatenate([np.maximum(w, 0), np.maximum(-w, 0)]))
    if pv.is_polyhedral:
        parts = [a.polyhedron() for a in atoms]
        A = np.vstack([A for A, _ in parts])
        b = np.concatenate([b for _, b in parts])
        res = linprog(-y, A_ub=A, b_ub=b, bounds=[(None, None)] * 3, method="highs")
        if res.status == 3:
            return float("inf")
        if res.status != 0:
            raise RuntimeError(f"support LP failed: {res.message}")
        return float(-res.fun)
    cons = [{"type": "ineq", "fun": (lambda d, a=a: 1.0 - a.gauge(d))} for a in pv.atoms]
    best = -np.inf
    for start in (np.zeros(3), 0.1 * y / max(np.linalg.norm(y), 1e-12)):
        res = minimize(lambda d: -y @ d, start, jac=lambda d: -y, constraints=cons,
                       bounds=[(-_BIG_M, _BIG_M)] * 3, method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 500})
        best = max(best, -res.fun)
    return float("inf") if best > 0.1 * _BIG_M * np.linalg.norm(y) else float(best)


def polar_max(pv: CanonicalPV, d: np.ndarray,
              v: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Maximise ``d^T y`` over ``y`` in the polar set (and ``v^T y >= 0`` when ``v`` is given).

    The polar set is parameterised by the atoms' polar blocks (ARCHITECTURE.md section 2),
    ``y = G w`` with ``sum_k t_k <= 1`` and ``||w_k||_q <= t_k`` in each block's norm. When
    every block's norm is polyhedral (q = 1 on nonnegative coordinates, or q = inf) this
    is a linear program (solved exactly); otherwise SLSQP with exact constraint gradients.

    Args:
        pv: The canonical PV.
        d: Offset from the centre (3,), in m.
        v: Ray direction (3,); omit for the node condition.

    Returns:
        The optimal value (>= 1 certifies that ``d`` is outside the interior, or that the
        ray from ``d`` along ``v`` never enters it) and a maximiser ``y`` (1/m).
    """
    # SciPy on first use: reading a scenario imports none of it
    from scipy.optimize import linprog, minimize

    d = np.asarray(d, dtype=float).reshape(3)
    blocks, G = polar_blocks(pv)
    K = len(blocks)
    nw = G.shape[1]
    n = nw + K
    # linear inequalities A_ub z <= b_ub over z = (w, t)
    total = np.zeros(n)
    total[nw:] = 1.0
    rows: list[np.ndarray] = [total]
    rhs: list[float] = [1.0]
    smooth: list[PolarBlock] = []
    bounds = [(None, None)] * nw + [(0.0, 1.0)] * K
    for b in blocks:
        if b.nonneg:
            for i in b.coords:
                bounds[i] = (0.0, None)
        if b.nonneg and b.q == 1.0:  # sum w <= t
            row = np.zeros(n)
            row[b.start:b.start + b.size] = 1.0
            row[nw + b.atom] = -1.0
            rows.append(row)
            rhs.append(0.0)
        elif np.isinf(b.q):  # -t <= w_a <= t
            for i in b.coords:
                for sign in (1.0, -1.0):
                    row = np.zeros(n)
                    row[i] = sign
                    row[nw + b.atom] = -1.0
                    rows.append(row)
                    rhs.append(0.0)
        else:
            smooth.append(b)
    A_ub = np.vstack(rows)
    b_ub = np.array(rhs)
    if v is not None:
        v = np.asarray(v, dtype=float).reshape(3)
        A_ub = np.vstack([A_ub, np.concatenate([-(G.T @ v), np.zeros(K)])])
        b_ub = np.append(b_ub, 0.0)
    c = np.concatenate([-(G.T @ d), np.zeros(K)])
    if not smooth:
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            raise RuntimeError(f"polar LP failed: {res.message}")
        return float(-res.fun), G @ res.x[:nw]

    def qnorm_con(z, b):
        return z[nw + b.atom] - np.linalg.norm(z[b.start:b.start + b.size], ord=b.q)

    def qnorm_jac(z, b):
        sl = slice(b.start, b.start + b.size)
        w = z[sl]
        nrm = np.linalg.norm(w, ord=b.q)
        jac = np.zeros(n)
        if nrm > 0:
            jac[sl] = -np.sign(w) * np.abs(w) ** (b.q - 1) / nrm ** (b.q - 1)
        jac[nw + b.atom] = 1.0
        return jac

    cons = [{"type": "ineq", "fun": lambda z: b_ub - A_ub @ z, "jac": lambda z: -A_ub}]
    cons += [{"type": "ineq", "fun": qnorm_con, "jac": qnorm_jac, "args": (b,)} for b in smooth]
    best_val, best_y = 0.0, np.zeros(3)  # y = 0 is always in the polar set
    rng = np.random.default_rng(0)
    for trial in range(3):
        z0 = np.zeros(n)
        z0[nw:] = 0.5 / K
        if trial:
            z0[:nw] = rng.normal(scale=1e-3, size=nw)
            for b in blocks:
                if b.nonneg:
                    z0[b.start:b.start + b.size] = np.abs(z0[b.start:b.start + b.size])
            z0[nw:] = rng.uniform(0.1, 0.9) / K
        res = minimize(lambda z: c @ z, z0, jac=lambda z: c, bounds=bounds, constraints=cons,
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
        y = G @ _repair(res.x[:nw], blocks)
        if v is not None and v @ y < -1e-9 * np.linalg.norm(v) * np.linalg.norm(y):
            continue
        if d @ y > best_val:
            best_val, best_y = float(d @ y), y
    return best_val, best_y


def _repair(w: np.ndarray, blocks: list[PolarBlock]) -> np.ndarray:
    """Project a nearly feasible polar point onto the polar set.

    Each block's scale t_k is reset to the exact norm of its coordinates (clipping
    nonnegative ones at zero), then all blocks shrink together until sum_k t_k <= 1. Every
    condition but the total is homogeneous, so the result is feasible.
    """
    w = w.copy()
    t = np.zeros(len(blocks))
    for k, b in enumerate(blocks):
        blk = w[b.start:b.start + b.size]
        if b.nonneg:
            blk[:] = np.maximum(blk, 0.0)
        t[k] = b.scale(blk)
    return w / max(1.0, t.sum())


def ray_min_gauge(pv: CanonicalPV, d: np.ndarray, v: np.ndarray, horizon: float = 1e6) -> float:
    """Smallest gauge along the ray ``d + beta v`` for ``beta`` in [0, horizon] (primal side).

    The gauge along a ray is convex in ``beta``: a geometric grid brackets the minimum,
    a bounded scalar search refines it.
    """
    # SciPy on first use: reading a scenario imports none of it
    from scipy.optimize import minimize_scalar

    d = np.asarray(d, dtype=float).reshape(3)
    v = np.asarray(v, dtype=float).reshape(3)

    def phi(b: float) -> float:
        return float(pv.gauge(pv.center + d + b * v))

    grid = np.concatenate([[0.0], np.geomspace(1e-6 * max(horizon, 1.0), horizon, 400)])
    vals = pv.gauge(pv.center + d + grid[:, None] * v)
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(phi, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12 * max(hi, 1.0)})
    return float(min(vals[k], res.fun))
