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
from scipy.optimize import linprog, minimize

from avoidopt.shapes.canonical import Atom, CanonicalPV, dual_order, norm_order

_BIG_M = 1e7  # box (m) that keeps the lifted support problems bounded


def _is_polyhedral(atoms: tuple[Atom, ...]) -> bool:
    return all(a.norm in ("1", "inf", "halfspace") for a in atoms)


def support(pv: CanonicalPV, y: np.ndarray) -> float:
    """Support function of the PV about its centre, ``sup { y^T d : d in C }`` (inf: unbounded)."""
    y = np.asarray(y, dtype=float).reshape(3)
    atoms = pv.atoms
    if len(atoms) == 1 and not atoms[0].is_halfspace and atoms[0].H.shape[0] == 3:
        H = atoms[0].H
        if abs(np.linalg.det(H)) > 1e-12 * np.linalg.norm(H) ** 3:
            q = dual_order(norm_order(atoms[0].norm))
            return float(np.linalg.norm(np.linalg.solve(H.T, y), ord=q))
    if _is_polyhedral(atoms):
        # variables: d (3) then one slack block s >= |H d| per 1-norm atom
        rows, rhs, n_extra, blocks = [], [], 0, []
        for a in atoms:
            r = a.H.shape[0]
            if a.norm == "1":
                blocks.append((a, n_extra))
                n_extra += r
        n = 3 + n_extra
        for a in atoms:
            H = a.H
            r = H.shape[0]
            if a.norm == "halfspace":
                rows.append(np.hstack([H, np.zeros((r, n_extra))]))
                rhs.append(np.ones(r))
            elif a.norm == "inf":
                rows += [np.hstack([H, np.zeros((r, n_extra))]),
                         np.hstack([-H, np.zeros((r, n_extra))])]
                rhs += [np.ones(r), np.ones(r)]
        for a, off in blocks:
            r = a.H.shape[0]
            sel = np.zeros((r, n_extra))
            sel[:, off:off + r] = np.eye(r)
            rows += [np.hstack([a.H, -sel]), np.hstack([-a.H, -sel])]
            rhs += [np.zeros(r), np.zeros(r)]
            total = np.zeros((1, n))
            total[0, 3 + off:3 + off + r] = 1.0
            rows.append(total)
            rhs.append(np.ones(1))
        c = np.concatenate([-y, np.zeros(n_extra)])
        res = linprog(c, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                      bounds=[(None, None)] * 3 + [(0, None)] * n_extra, method="highs")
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

    The polar set is parameterised as in ARCHITECTURE.md section 2, ``y = sum_k H_k^T w_k``
    with ``sum_k t_k <= 1`` and ``||w_k||_{q*} <= t_k``. With polyhedral atoms only this is
    a linear program (solved exactly); otherwise SLSQP with exact constraint gradients.

    Args:
        pv: The canonical PV.
        d: Offset from the centre (3,), in m.
        v: Ray direction (3,); omit for the node condition.

    Returns:
        The optimal value (>= 1 certifies that ``d`` is outside the interior, or that the
        ray from ``d`` along ``v`` never enters it) and a maximiser ``y`` (1/m).
    """
    d = np.asarray(d, dtype=float).reshape(3)
    atoms = pv.atoms
    sizes = [a.H.shape[0] for a in atoms]
    K = len(atoms)
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    nw = int(offs[-1])
    n = nw + K
    G = np.hstack([a.H.T for a in atoms])  # y = G w
    # linear inequalities A_ub z <= b_ub over z = (w, t)
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    total = np.zeros(n)
    total[nw:] = 1.0
    rows.append(total)
    rhs.append(1.0)
    smooth: list[tuple[slice, int, float]] = []  # (w block, atom, dual order q) for SLSQP
    bounds = [(None, None)] * nw + [(0.0, 1.0)] * K
    for k, a in enumerate(atoms):
        sl = slice(offs[k], offs[k + 1])
        if a.is_halfspace:  # z >= 0, 1^T z <= t
            for i in range(sl.start, sl.stop):
                bounds[i] = (0.0, None)
            row = np.zeros(n)
            row[sl] = 1.0
            row[nw + k] = -1.0
            rows.append(row)
            rhs.append(0.0)
        elif a.norm == "1":  # dual inf-norm: -t <= w_r <= t
            for i in range(sl.start, sl.stop):
                for sign in (1.0, -1.0):
                    row = np.zeros(n)
                    row[i] = sign
                    row[nw + k] = -1.0
                    rows.append(row)
                    rhs.append(0.0)
        elif a.norm == "inf":  # dual 1-norm: s^T w <= t for every sign vector s
            r = sl.stop - sl.start
            for signs in np.array(np.meshgrid(*[[-1.0, 1.0]] * r)).reshape(r, -1).T:
                row = np.zeros(n)
                row[sl] = signs
                row[nw + k] = -1.0
                rows.append(row)
                rhs.append(0.0)
        else:
            p = norm_order(a.norm)
            smooth.append((sl, k, dual_order(p)))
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

    def qnorm_con(z, sl, k, q):
        return z[nw + k] - np.linalg.norm(z[sl], ord=q)

    def qnorm_jac(z, sl, k, q):
        w = z[sl]
        nrm = np.linalg.norm(w, ord=q)
        jac = np.zeros(n)
        if nrm > 0:
            jac[sl] = -np.sign(w) * np.abs(w) ** (q - 1) / nrm ** (q - 1)
        jac[nw + k] = 1.0
        return jac

    cons = [{"type": "ineq", "fun": lambda z: b_ub - A_ub @ z, "jac": lambda z: -A_ub}]
    cons += [{"type": "ineq", "fun": qnorm_con, "jac": qnorm_jac, "args": blk} for blk in smooth]
    best_val, best_y = 0.0, np.zeros(3)  # y = 0 is always in the polar set
    rng = np.random.default_rng(0)
    for trial in range(3):
        z0 = np.zeros(n)
        z0[nw:] = 0.5 / K
        if trial:
            z0[:nw] = rng.normal(scale=1e-3, size=nw)
            z0[nw:] = rng.uniform(0.1, 0.9) / K
        res = minimize(lambda z: c @ z, z0, jac=lambda z: c, bounds=bounds, constraints=cons,
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
        y = G @ _repair(res.x[:nw], atoms, offs)
        if v is not None and v @ y < -1e-9 * np.linalg.norm(v) * np.linalg.norm(y):
            continue
        if d @ y > best_val:
            best_val, best_y = float(d @ y), y
    return best_val, best_y


def _repair(w: np.ndarray, atoms: tuple[Atom, ...], offs: np.ndarray) -> np.ndarray:
    """Project a nearly feasible polar point onto the polar set.

    Each atom's scale t_k is reset to the exact dual norm of its block (clipping halfspace
    weights at zero), then all blocks shrink together until sum_k t_k <= 1. Every condition
    but the total is homogeneous, so the result is feasible.
    """
    w = w.copy()
    t = np.zeros(len(atoms))
    for k, a in enumerate(atoms):
        blk = w[offs[k]:offs[k + 1]]
        if a.is_halfspace:
            blk[:] = np.maximum(blk, 0.0)
            t[k] = blk.sum()
        else:
            t[k] = np.linalg.norm(blk, ord=dual_order(norm_order(a.norm)))
    return w / max(1.0, t.sum())


def ray_min_gauge(pv: CanonicalPV, d: np.ndarray, v: np.ndarray, horizon: float = 1e6) -> float:
    """Smallest gauge along the ray ``d + beta v`` for ``beta`` in [0, horizon] (primal side).

    The gauge along a ray is convex in ``beta``: a geometric grid brackets the minimum,
    a bounded scalar search refines it.
    """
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
