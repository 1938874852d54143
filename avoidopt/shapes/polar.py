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

from avoidopt.shapes.blocks import NormTerm, PolarBlock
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
            G = block.columns(H)
            if G.shape == (3, 3):  # y = G w has one solution: in the block or not
                return block.scale(w) if np.all(w >= block.lower()) else float("inf")
            if G.shape == (3, 6) and np.array_equal(G[:, 3:], -G[:, :3]):  # split w+, w-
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
    ``y = G w`` with ``sum_k t_k <= 1``, each block's coordinates above its
    :meth:`~avoidopt.shapes.atoms.PolarBlock.lower` and its scale (a sum of norm terms,
    :meth:`~avoidopt.shapes.atoms.PolarBlock.terms`) at most ``t_k``. When every term is
    polyhedral (q = 1 or inf) this is a linear program (solved exactly: a 1-norm term on
    nonnegative coordinates is their sum, an inf-norm of the coordinates is a box, any
    other term has its own bound variables); otherwise SLSQP with exact constraint
    gradients, from three starts. SLSQP's points are repaired onto the polar set, so its
    value never exceeds the true maximum, but it may stop short of it on extreme shapes:
    a capsule 0.1 m across and 10 km long gave 0 where the gauge is 2.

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
    lp = _PolarLP(blocks, G.shape[1])
    A_ub, b_ub, bounds, smooth = lp.rows()
    n = lp.n
    if v is not None:
        v = np.asarray(v, dtype=float).reshape(3)
        A_ub = np.vstack([A_ub, np.concatenate([-(G.T @ v), np.zeros(n - lp.nw)])])
        b_ub = np.append(b_ub, 0.0)
    c = np.concatenate([-(G.T @ d), np.zeros(n - lp.nw)])
    if not smooth:
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            raise RuntimeError(f"polar LP failed: {res.message}")
        return float(-res.fun), G @ res.x[:lp.nw]
    nw, K = lp.nw, len(blocks)

    def scale_con(z, b):
        return z[nw + b.atom] - b.scale(z[b.start:b.start + b.size])

    def scale_jac(z, b):
        jac = np.zeros(n)
        jac[b.start:b.start + b.size] = -b.scale_gradient(z[b.start:b.start + b.size])
        jac[nw + b.atom] = 1.0
        return jac

    cons = [{"type": "ineq", "fun": lambda z: b_ub - A_ub @ z, "jac": lambda z: -A_ub}]
    cons += [{"type": "ineq", "fun": scale_con, "jac": scale_jac, "args": (b,)} for b in smooth]
    best_val, best_y = 0.0, np.zeros(3)  # y = 0 is always in the polar set
    rng = np.random.default_rng(0)
    for trial in range(3):
        z0 = np.zeros(n)
        z0[nw:nw + K] = 0.5 / K
        if trial:
            z0[:nw] = rng.normal(scale=1e-3, size=nw)
            for b in blocks:
                sl = slice(b.start, b.start + b.size)
                z0[sl] = np.where(b.lower() >= 0, np.abs(z0[sl]), z0[sl])
            z0[nw:nw + K] = rng.uniform(0.1, 0.9) / K
        res = minimize(lambda z: c @ z, z0, jac=lambda z: c, bounds=bounds, constraints=cons,
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
        y = G @ _repair(res.x[:nw], blocks)
        if v is not None and v @ y < -1e-9 * np.linalg.norm(v) * np.linalg.norm(y):
            continue
        if d @ y > best_val:
            best_val, best_y = float(d @ y), y
    return best_val, best_y


class _PolarLP:
    """The linear part of :func:`polar_max`: variables ``z = (w, t, s)``, rows and bounds.

    ``s`` are the bound variables of polyhedral terms that need them (a 1-norm of free
    coordinates or of a map, an inf-norm of a map, or any term beside others).
    """

    def __init__(self, blocks: list[PolarBlock], nw: int):
        self.blocks, self.nw = blocks, nw
        self.K = len(blocks)
        self.aux = 0
        self.plan: list[tuple[PolarBlock, list]] = []  # per block: (term, its s indices)
        for b in blocks:
            terms = []
            for term in b.terms():
                rows = b.size if term.L is None else term.L.shape[0]
                need = not _bare(b, term) and term.q in (1.0, np.inf)
                width = (rows if term.q == 1.0 else 1) if need else 0
                terms.append((term, list(range(self.aux, self.aux + width))))
                self.aux += width
            self.plan.append((b, terms))
        self.n = nw + self.K + self.aux

    def rows(self) -> tuple[np.ndarray, np.ndarray, list, list[PolarBlock]]:
        """``A_ub z <= b_ub``, the variables' bounds, and the blocks left to SLSQP."""
        n, nw, K = self.n, self.nw, self.K
        total = np.zeros(n)
        total[nw:nw + K] = 1.0
        rows: list[np.ndarray] = [total]
        rhs: list[float] = [1.0]
        bounds = [(None, None)] * nw + [(0.0, 1.0)] * K + [(0.0, None)] * self.aux
        smooth: list[PolarBlock] = []
        for b, terms in self.plan:
            for i, lo in zip(b.coords, b.lower(), strict=True):
                if np.isfinite(lo):
                    bounds[i] = (float(lo), None)
            if any(term.q not in (1.0, np.inf) for term, _ in terms):
                smooth.append(b)
                continue
            if len(terms) == 1 and not terms[0][1]:  # the bare forms, as before
                term = terms[0][0]
                if term.q == 1.0:  # weight sum w <= t
                    row = np.zeros(n)
                    row[b.start:b.start + b.size] = term.weight
                    row[nw + b.atom] = -1.0
                    rows.append(row)
                    rhs.append(0.0)
                else:  # -t <= w_a <= t
                    for i in b.coords:
                        for sign in (1.0, -1.0):
                            row = np.zeros(n)
                            row[i] = sign
                            row[nw + b.atom] = -1.0
                            rows.append(row)
                            rhs.append(0.0)
                continue
            scale_row = np.zeros(n)  # sum of the terms' values <= t
            scale_row[nw + b.atom] = -1.0
            for term, idx in terms:
                L = np.eye(b.size) if term.L is None else term.L
                if not idx:  # a bare 1-norm term on nonnegative coordinates: its sum
                    scale_row[b.start:b.start + b.size] += term.weight * L.sum(axis=0)
                    continue
                for r, Lr in enumerate(L):  # s >= +-(L w)_r
                    s = nw + K + (idx[r] if term.q == 1.0 else idx[0])
                    for sign in (1.0, -1.0):
                        row = np.zeros(n)
                        row[b.start:b.start + b.size] = sign * Lr
                        row[s] = -1.0
                        rows.append(row)
                        rhs.append(0.0)
                for s in idx:
                    scale_row[nw + K + s] += term.weight
            rows.append(scale_row)
            rhs.append(0.0)
        return np.vstack(rows), np.array(rhs), bounds, smooth


def _bare(b: PolarBlock, term: NormTerm) -> bool:
    """A 1-norm of nonnegative coordinates (their sum) or, alone, an inf-norm of them."""
    if term.L is not None:
        return False
    if term.q == 1.0:
        return bool(np.all(b.lower() >= 0))
    return len(b.terms()) == 1 and term.weight == 1.0


def _repair(w: np.ndarray, blocks: list[PolarBlock]) -> np.ndarray:
    """Project a nearly feasible polar point onto the polar set.

    Each block's scale t_k is reset to the exact scale of its coordinates (clipping
    them at their lower bounds), then all blocks shrink together until sum_k t_k <= 1.
    Every condition but the total is homogeneous, so the result is feasible.
    """
    w = w.copy()
    t = np.zeros(len(blocks))
    for k, b in enumerate(blocks):
        blk = w[b.start:b.start + b.size]
        blk[:] = np.maximum(blk, b.lower())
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
