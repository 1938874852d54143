"""The closed forms of :mod:`avoidopt.verify.clearance`: which a region has, and its values.

:func:`classify` reads a region's parts (about its reference point) as a ``prism`` (a
convex x-y polygon times a z interval), a ``disc`` (a circle times a z interval), a
``cap`` (a ball cut by at most one halfspace) or a ``bound`` (none: the region's own
lower bound). :class:`Pairs` gathers the numbers of one region per pair and evaluates the
signed distances of many positions at once. Nothing here comes from the optimiser.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import HalfspaceIntersection

from avoidopt.verify.parts import NormPart
from avoidopt.verify.regions import Region

FLAT = 1e-9
"""A row component this small is zero (a horizontal or vertical face)."""


class Pairs:
    """The numbers of regions ``k`` (one per pair), gathered by closed form once.

    ``c`` is the :class:`~avoidopt.verify.clearance.Clearance` that holds them.
    """

    def __init__(self, c: Any, k: np.ndarray):
        self.n = len(k)
        self.ref, self.t_ref, self.velocity = c.ref[k], c.t_ref[k], c.velocity[k]
        self.moving = bool(c.moving[k].any())
        z_lo, z_hi = c.z_lo[k] - c.ref[k, 2], c.z_hi[k] - c.ref[k, 2]
        kinds = c.kind[k]
        self.groups: list[tuple[str, np.ndarray, tuple]] = []
        prisms = np.flatnonzero(kinds == "prism")
        bucket = c._bucket[k[prisms]]
        for bk in np.unique(bucket).tolist():
            idx = prisms[bucket == bk]
            j = c._slot[k[idx]]
            self.groups.append(("prism", idx, (*(a[j] for a in c._buckets[bk]),
                                               z_lo[idx], z_hi[idx])))
        idx = np.flatnonzero(kinds == "disc")
        if idx.size:
            self.groups.append(("disc", idx, (c._disc_radius[k[idx]], z_lo[idx],
                                              z_hi[idx])))
        idx = np.flatnonzero(kinds == "cap")
        if idx.size:
            kk = k[idx]
            self.groups.append(("cap", idx, (c._cap_r[kk], c._cap_n[kk], c._cap_h[kk])))
        bound = np.flatnonzero(kinds == "bound")
        hb = c._hbucket[k[bound]]
        for bk in np.unique(hb[hb >= 0]).tolist():  # halfspace rows only: stacked
            idx = bound[hb == bk]
            j = c._hslot[k[idx]]
            self.groups.append(("half", idx, tuple(a[j] for a in c._hbuckets[bk])))
        idx = bound[hb < 0]
        if idx.size:
            self.groups.append(("bound", idx, (k[idx], c.regions)))

    def signed(self, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Signed distances (m) of positions ``p`` (n, 3) at times ``t``, one per pair."""
        d = np.asarray(p, float) - self.ref
        if self.moving:
            d = d - (np.asarray(t, float) - self.t_ref)[:, None] * self.velocity
        out = np.empty(self.n)
        for kind, idx, data in self.groups:
            dd = d[idx]
            if kind == "prism":
                V, E, ee, Nr, Bo, z_lo, z_hi = data
                q = dd[:, None, :2]
                rel = q - V
                lam = np.clip(np.einsum("nmi,nmi->nm", rel, E) / ee, 0.0, 1.0)
                edge = np.sqrt(((rel - lam[..., None] * E) ** 2).sum(axis=2).min(axis=1))
                excess = (np.einsum("nmi,ni->nm", Nr, dd[:, :2]) - Bo).max(axis=1)
                out[idx] = _product(np.where(excess > 0.0, edge, excess), dd[:, 2],
                                    z_lo, z_hi)
            elif kind == "disc":
                r, z_lo, z_hi = data
                out[idx] = _product(np.hypot(dd[:, 0], dd[:, 1]) - r, dd[:, 2], z_lo, z_hi)
            elif kind == "cap":
                out[idx] = _cap_signed(*data, dd)
            elif kind == "half":  # the region's excess: its largest row excess
                A, b = data
                out[idx] = (np.einsum("nmi,ni->nm", A, dd) - b).max(axis=1)
            else:
                regions_k, regions = data
                for r in np.unique(regions_k).tolist():
                    sel = regions_k == r
                    out[idx[sel]] = regions[r].excess(dd[sel])
        return out


def _product(xy: np.ndarray, z: np.ndarray, z_lo: np.ndarray, z_hi: np.ndarray
             ) -> np.ndarray:
    """Signed distance to (a convex x-y set) x [z_lo, z_hi] from the x-y signed distance."""
    ez = np.maximum(z_lo - z, z - z_hi)
    ez = np.where(np.isfinite(ez), ez, -np.inf)
    outside = (xy > 0.0) | (ez > 0.0)
    return np.where(outside, np.hypot(np.maximum(xy, 0.0), np.maximum(ez, 0.0)),
                    np.maximum(xy, ez))


def _cap_signed(r: np.ndarray, n: np.ndarray, h: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Signed distances of offsets ``d`` (k, 3) to balls ``|d| <= r`` cut by ``n . d <= h``.

    Outside, the least distance to the candidates that lie in the set: the ball's
    projection (if in the cut), the face's projection (if within the rim) and the rim's
    nearest point; the set's nearest point is one of them.
    """
    nd = np.einsum("ki,ki->k", n, d)
    rd = np.linalg.norm(d, axis=1)
    inside = (rd <= r) & (nd <= h)
    ball_ok = (rd > 0) & (r * nd <= (h + 1e-12) * np.where(rd > 0, rd, 1.0))
    best = np.where(ball_ok, rd - r, np.inf)
    cut = np.abs(h) < r
    rho = np.sqrt(np.maximum(r * r - h * h, 0.0))
    perp = d - nd[:, None] * n
    pn = np.linalg.norm(perp, axis=1)
    best = np.where(cut & (pn <= rho) & (nd > h), np.minimum(best, nd - h), best)
    u = np.where((pn > 0)[:, None], perp / np.where(pn > 0, pn, 1.0)[:, None], _any_perp(n))
    rim = np.linalg.norm(d - (h[:, None] * n + rho[:, None] * u), axis=1)
    best = np.where(cut, np.minimum(best, rim), best)
    return np.where(inside, np.maximum(rd - r, nd - h), best)


def _any_perp(n: np.ndarray) -> np.ndarray:
    """A unit vector (k, 3) perpendicular to each unit row of ``n``."""
    a = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = a - np.einsum("ki,ki->k", a, n)[:, None] * n
    return u / np.linalg.norm(u, axis=1)[:, None]


def classify(r: Region):
    """The closed form of a region (see the module) and its numbers, about ``r.ref``."""
    rows, offs = [], []
    norms = []
    for part in r.parts:
        flat_rows = part.halfspaces()  # a polytope block, or an inf-norm's +-M_i d <= 1
        if flat_rows is not None:
            rows.append(flat_rows[0])
            offs.append(flat_rows[1])
        elif isinstance(part, NormPart):
            norms.append((part.q, part.M))
        else:  # a part with no closed form here: its own excess bounds it
            return "bound", None
    A = np.vstack(rows) if rows else np.zeros((0, 3))
    c = np.concatenate(offs) if offs else np.zeros(0)
    flat = np.abs(A[:, 2]) <= FLAT
    vertical = (np.abs(A[:, 0]) <= FLAT) & (np.abs(A[:, 1]) <= FLAT)
    zlo, zhi = -np.inf, np.inf
    for row, off in zip(A[vertical], c[vertical], strict=True):
        if row[2] > 0:
            zhi = min(zhi, off / row[2])
        else:
            zlo = max(zlo, off / row[2])  # row[2] < 0: z >= off / row[2]
    if not norms and (flat | vertical).all() and flat.any() and zlo < zhi:
        poly = _polygon(A[flat, :2], c[flat])
        if poly is not None:
            return "prism", (*poly, zlo, zhi)
    if len(norms) == 1 and norms[0][0] == 2.0:
        M = norms[0][1]
        if M.shape[0] == 2 and np.all(np.abs(M[:, 2]) <= FLAT) and (vertical.all()):
            G = M[:, :2] @ M[:, :2].T
            if np.allclose(G, G[0, 0] * np.eye(2), rtol=1e-9, atol=0.0) and zlo < zhi:
                return "disc", (1.0 / np.sqrt(G[0, 0]), zlo, zhi)
        if M.shape == (3, 3) and len(A) <= 1:
            G = M.T @ M
            if np.allclose(G, G[0, 0] * np.eye(3), rtol=1e-9, atol=0.0):
                rad = 1.0 / np.sqrt(G[0, 0])
                if len(A) == 0:
                    return "cap", (rad, np.array([0.0, 0.0, 1.0]), 2.0 * rad)
                nrm = float(np.linalg.norm(A[0]))
                return "cap", (rad, A[0] / nrm, float(c[0]) / nrm)
    return "bound", None


def _polygon(N: np.ndarray, b: np.ndarray):
    """Vertices (counter-clockwise), unit normals and offsets of ``{x : N x <= b}`` in 2-D.

    None when the polygon is empty, unbounded or has no interior point at the origin.
    """
    n = np.linalg.norm(N, axis=1)
    N, b = N / n[:, None], b / n
    if not np.all(b > 0):  # the origin (the region's reference point) is not inside
        return None
    try:
        hs = HalfspaceIntersection(np.column_stack([N, -b]), np.zeros(2))
    except Exception:  # noqa: BLE001 -- unbounded or degenerate: no closed form
        return None
    v = hs.intersections
    if not np.all(np.isfinite(v)):
        return None
    ang = np.arctan2(*(v - v.mean(axis=0)).T[::-1])
    v = v[np.argsort(ang)]
    keep = np.r_[True, np.linalg.norm(np.diff(v, axis=0), axis=1) > 1e-9]
    return v[keep], N, b
