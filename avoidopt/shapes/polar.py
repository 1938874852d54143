"""Support function and polar-set problems of canonical PVs, solved numerically with SciPy.

These are the small convex programs behind Lemma 2 and Proposition 1 of the paper:

* ``support(pv, y) = sup { y^T d : d in C }`` (the support function of C, in m),
* ``polar_max(pv, d, v) = max { d^T y : y in C°, v^T y >= 0 }`` (equal to the gauge of ``d``
  when ``v`` is omitted, and to the smallest gauge along the ray ``d + beta v`` otherwise).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog, minimize

from avoidopt.shapes.canonical import Atom, CanonicalPV, norm_order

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
            from avoidopt.shapes.canonical import dual_order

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
    with ``sum_k t_k <= 1`` and ``||w_k||_{q*} <= t_k``.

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
    # variables: per atom w_k (size r_k), then t (K)
    offs = np.concatenate([[0], np.cumsum(sizes)])
    nw = int(offs[-1])
    n = nw + K
    G = np.hstack([a.H.T for a in atoms])  # y = G w

    def y_of(z: np.ndarray) -> np.ndarray:
        return G @ z[:nw]

    cons = [{"type": "ineq", "fun": lambda z: 1.0 - z[nw:].sum(),
             "jac": lambda z: np.concatenate([np.zeros(nw), -np.ones(K)])}]
    bounds = [(None, None)] * nw + [(0.0, 1.0)] * K
    for k, a in enumerate(atoms):
        sl = slice(int(offs[k]), int(offs[k + 1]))
        if a.is_halfspace:
            for i in range(sl.start, sl.stop):
                bounds[i] = (0.0, None)
            cons.append({"type": "ineq", "fun": lambda z, sl=sl, k=k: z[nw + k] - z[sl].sum()})
        else:
            q_of = {"1": np.inf, "inf": 1.0, "2": 2.0}
            p = norm_order(a.norm)
            q = q_of.get(a.norm, p / (p - 1.0) if np.isfinite(p) and p > 1 else 1.0)
            if q == 2.0:
                cons.append({"type": "ineq",
                             "fun": lambda z, sl=sl, k=k: z[nw + k] ** 2 - z[sl] @ z[sl]})
            elif np.isinf(q):
                cons.append({"type": "ineq", "fun": lambda z, sl=sl, k=k: z[nw + k] - z[sl]})
                cons.append({"type": "ineq", "fun": lambda z, sl=sl, k=k: z[nw + k] + z[sl]})
            else:
                cons.append({"type": "ineq", "fun": lambda z, sl=sl, k=k, q=q:
                             z[nw + k] - np.linalg.norm(z[sl], ord=q)})
    if v is not None:
        v = np.asarray(v, dtype=float).reshape(3)
        cons.append({"type": "ineq", "fun": lambda z: v @ y_of(z),
                     "jac": lambda z: np.concatenate([G.T @ v, np.zeros(K)])})
    obj_grad = np.concatenate([-(G.T @ d), np.zeros(K)])
    best_val, best_y = -np.inf, np.zeros(3)
    rng = np.random.default_rng(0)
    for trial in range(4):
        z0 = np.zeros(n) if trial == 0 else rng.uniform(0, 1.0 / (n + 1), n)
        res = minimize(lambda z: obj_grad @ z, z0, jac=lambda z: obj_grad, bounds=bounds,
                       constraints=cons, method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
        z = res.x
        feasible = all(np.all(np.asarray(c["fun"](z)) >= -1e-7) for c in cons)
        if feasible and -res.fun > best_val:
            best_val, best_y = float(-res.fun), y_of(z)
    return best_val, best_y


def ray_min_gauge(pv: CanonicalPV, d: np.ndarray, v: np.ndarray, horizon: float = 1e6) -> float:
    """Smallest gauge along the ray ``d + beta v`` for ``beta`` in [0, horizon] (primal side).

    The gauge along a ray is convex in ``beta``, so a bracketed scalar search is exact up to
    its tolerance.
    """
    from scipy.optimize import minimize_scalar

    d = np.asarray(d, dtype=float).reshape(3)
    v = np.asarray(v, dtype=float).reshape(3)

    def phi(b: float) -> float:
        return float(pv.gauge(pv.center + d + b * v))

    res = minimize_scalar(phi, bounds=(0.0, horizon), method="bounded",
                          options={"xatol": 1e-10 * horizon})
    return float(min(phi(0.0), res.fun, phi(horizon)))
