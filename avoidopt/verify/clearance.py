"""Fast signed distances (m) from the verifier's regions to points, chords and half-lines.

The conic programs of :mod:`avoidopt.verify.distance` are exact for any region but cost
milliseconds each; a recovery manoeuvre checked every cycle against thousands of buildings
needs microseconds. Most PVs have a closed form, and this module uses it:

* ``prism``: a convex polygon in x-y (its halfspace rows with no z component, including
  an inf-norm box turned about z only) times an interval in z. A product of two convex
  sets in orthogonal subspaces: the distance is ``hypot(d_xy, d_z)``, ``d_xy`` the exact
  point-to-polygon distance over the polygon's edges. Buildings, boxes, prisms.
* ``disc``: a circle in x-y (a 2-norm part ``||M d|| <= 1`` whose rows are x-y only, with
  ``M M^T = I / r^2``) times an interval in z (infinite or finite cylinders).
* ``cap``: a ball, cut by at most one halfspace (hemispheres): the closest point is the
  ball's projection, the cut face's, or the rim's, whichever is in the set.
* ``bound``: anything else (ellipsoids, p-norm balls, tilted polytopes): the region's
  :meth:`~avoidopt.verify.regions.Region.excess`, a 1-Lipschitz lower bound on the distance
  (exact inside a polytope). Flagged ``exact: false`` wherever it is the answer.

Every value is the signed distance (negative inside: the depth), convex and 1-Lipschitz
in the position. So along a segment of length ``l`` the least value lies within the
golden-section bracket that holds the minimiser, and ``f(best) - width * l`` is a sound
lower bound: the segment minima below are that bound, to 1e-6 of the segment's length.

Which regions a segment can be near comes from a spatial index (shapely's STRtree over
the regions' x-y boxes, then their z ranges), not a loop over PVs; moving regions are
tested by their bounding balls at the segment's times. Nothing here comes from
``avoidopt.shapes`` or the optimiser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely import STRtree, box

from avoidopt.verify.closed_form import Pairs, classify
from avoidopt.verify.parts import HalfPart
from avoidopt.verify.regions import Region

GOLDEN_ITERATIONS = 30
"""Golden-section steps on a segment that may be near: the bracket shrinks to 6e-7 of it."""
RAY_PIECE_M = 100.0
"""A half-line is checked as pieces of at most this length (m) up to where nothing is near."""
STACKED_ROWS = 16
"""A halfspace region of at most this many rows has its excess stacked with the others'."""
QUERY_RUN = 16
"""Consecutive segments the spatial index is asked about at once (:meth:`Clearance.candidates`)."""
RAY_FAR_M = 1e6
"""Where a half-line that never leaves the scene's box is cut (m): an unbounded region's
axis it runs along (a vertical ray inside an infinite cylinder) is rare and far inside."""


@dataclass(frozen=True)
class Segments:
    """Segments between ``(a, t_a)`` and ``(b, t_b)``: positions (n, 3), m; times (n,), s.

    A moving region is where it is at each end's time; the offset from it is linear
    along the segment, so the segment is one in the region's frame too.
    """

    a: np.ndarray
    b: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray

    @classmethod
    def path(cls, p: np.ndarray, t: np.ndarray) -> Segments:
        """The chords of a sampled path: positions (n, 3), times (n,); one point: one point."""
        p = np.atleast_2d(np.asarray(p, float))
        t = np.asarray(t, float).reshape(-1)
        if len(p) == 1:
            return cls(p, p, t, t)
        return cls(p[:-1], p[1:], t[:-1], t[1:])

    def __len__(self) -> int:
        return len(self.a)


@dataclass(frozen=True)
class Nearest:
    """The least signed distance of each segment (m) and the region (index) it is to.

    ``distance_m`` is ``+inf`` where no region is within the query's reach (the true
    value is then more than the reach); ``exact`` is False where it came from a lower
    bound (a ``bound`` region).
    """

    distance_m: np.ndarray
    region: np.ndarray
    exact: np.ndarray


class Clearance:
    """The regions of a scene, classified and indexed for fast signed distances.

    Args:
        regions: The verifier's regions (:func:`~avoidopt.verify.regions.from_scenario`).
    """

    def __init__(self, regions: list[Region]):
        self.regions = list(regions)
        self.names = [r.name for r in self.regions]
        n = len(self.regions)
        self.kind = np.empty(n, dtype=object)
        self.ref = np.array([r.ref for r in self.regions], float).reshape(-1, 3)
        self.velocity = np.array([r.velocity for r in self.regions], float).reshape(-1, 3)
        self.t_ref = np.array([r.t_ref_s for r in self.regions], float)
        self.radius = np.array([r.radius_m for r in self.regions], float)
        self.moving = np.any(self.velocity != 0.0, axis=1)
        self.z_lo = np.full(n, -np.inf)
        self.z_hi = np.full(n, np.inf)
        lo_xy = np.full((n, 2), -np.inf)
        hi_xy = np.full((n, 2), np.inf)
        polys: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._disc_radius = np.zeros(n)
        self._caps: dict[int, tuple[float, np.ndarray, float]] = {}
        for k, r in enumerate(self.regions):
            kind, data = classify(r)
            self.kind[k] = kind
            if kind == "prism":
                verts, normals, offs, zlo, zhi = data
                polys[k] = (verts, normals, offs)
                self.z_lo[k], self.z_hi[k] = r.ref[2] + zlo, r.ref[2] + zhi
                lo_xy[k] = r.ref[:2] + verts.min(axis=0)
                hi_xy[k] = r.ref[:2] + verts.max(axis=0)
            elif kind == "disc":
                rad, zlo, zhi = data
                self._disc_radius[k] = rad
                self.z_lo[k], self.z_hi[k] = r.ref[2] + zlo, r.ref[2] + zhi
                lo_xy[k], hi_xy[k] = r.ref[:2] - rad, r.ref[:2] + rad
            elif kind == "cap":
                self._caps[k] = data
                rad = data[0]
                lo_xy[k], hi_xy[k] = r.ref[:2] - rad, r.ref[:2] + rad
                self.z_lo[k], self.z_hi[k] = r.ref[2] - rad, r.ref[2] + rad
            elif np.isfinite(r.radius_m):
                lo_xy[k], hi_xy[k] = r.ref[:2] - r.radius_m, r.ref[:2] + r.radius_m
                self.z_lo[k], self.z_hi[k] = r.ref[2] - r.radius_m, r.ref[2] + r.radius_m
        # polygons in buckets of vertex counts up to a power of two, each padded to it (a
        # repeated vertex is a zero-length edge): a 40-gon does not widen every 4-gon
        self._bucket = np.full(n, -1)
        self._slot = np.zeros(n, int)
        self._buckets: list[tuple[np.ndarray, ...]] = []
        counts = {k: len(v) for k, (v, _, _) in polys.items()}
        for size in sorted({1 << int(np.ceil(np.log2(max(c, 3)))) for c in counts.values()}):
            ks = [k for k, c in counts.items() if size // 2 < max(c, 3) <= size]
            V = np.zeros((len(ks), size, 2))
            Nr = np.zeros((len(ks), size, 2))
            Bo = np.zeros((len(ks), size))
            for j, k in enumerate(ks):
                v, nr, b = polys[k]
                V[j] = np.vstack([v, np.repeat(v[-1:], size - len(v), axis=0)])
                Nr[j] = np.vstack([nr, np.repeat(nr[:1], size - len(nr), axis=0)])
                Bo[j] = np.concatenate([b, np.repeat(b[:1], size - len(b))])
                self._bucket[k], self._slot[k] = len(self._buckets), j
            E = np.roll(V, -1, axis=1) - V
            ee = np.einsum("nmi,nmi->nm", E, E)
            self._buckets.append((V, E, np.where(ee > 0, ee, 1.0), Nr, Bo))
        self._half_buckets(n)
        self._cap_r = np.ones(n)
        self._cap_n = np.tile([0.0, 0.0, 1.0], (n, 1))
        self._cap_h = np.full(n, 2.0)
        for k, (rad, nrm, h) in self._caps.items():
            self._cap_r[k], self._cap_n[k], self._cap_h[k] = rad, nrm, h
        boxed = ~self.moving & np.isfinite(lo_xy).all(axis=1) & np.isfinite(hi_xy).all(axis=1)
        self._boxed = np.flatnonzero(boxed)
        self._always = np.flatnonzero(~boxed)  # moving or unbounded in x-y
        bx = self._boxed
        self._tree = STRtree(box(lo_xy[bx, 0], lo_xy[bx, 1], hi_xy[bx, 0], hi_xy[bx, 1]))
        self.lo_xy, self.hi_xy = lo_xy, hi_xy
        fin = boxed
        self.scene_lo = np.r_[lo_xy[fin].min(axis=0) if fin.any() else np.zeros(2),
                              self.z_lo[fin].min(initial=np.inf) if fin.any() else 0.0]
        self.scene_hi = np.r_[hi_xy[fin].max(axis=0) if fin.any() else np.zeros(2),
                              self.z_hi[fin].max(initial=-np.inf) if fin.any() else 0.0]

    def _half_buckets(self, n: int) -> None:
        """The rows of each ``bound`` region made of halfspace parts only, stacked.

        Its excess is the largest row excess over all its parts' rows. Up to
        :data:`STACKED_ROWS` rows (a terrain cell has 6 or 7); a region of more rows (a
        terrain tile's hull) is met by few regions and many points each, which its own
        product serves better. Regions in buckets
        of row counts up to a power of two, each padded with its first row (a repeated row
        leaves the largest unchanged), so a terrain cell's excess is one array expression.
        """
        self._hbucket = np.full(n, -1)
        self._hslot = np.zeros(n, int)
        self._hbuckets: list[tuple[np.ndarray, np.ndarray]] = []
        rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for k, r in enumerate(self.regions):
            if (self.kind[k] == "bound" and r.parts
                    and all(isinstance(q, HalfPart) for q in r.parts)
                    and sum(len(q.b) for q in r.parts) <= STACKED_ROWS):
                rows[k] = (np.vstack([q.A for q in r.parts]),
                           np.concatenate([q.b for q in r.parts]))
        sizes = {k: 1 << int(np.ceil(np.log2(max(len(b), 1)))) for k, (_, b) in rows.items()}
        for size in sorted(set(sizes.values())):
            ks = [k for k, c in sizes.items() if c == size]
            A = np.zeros((len(ks), size, 3))
            b = np.zeros((len(ks), size))
            for j, k in enumerate(ks):
                a_k, b_k = rows[k]
                pad = size - len(b_k)
                A[j] = np.vstack([a_k, np.repeat(a_k[:1], pad, axis=0)])
                b[j] = np.concatenate([b_k, np.repeat(b_k[:1], pad)])
                self._hbucket[k], self._hslot[k] = len(self._hbuckets), j
            self._hbuckets.append((A, b))

    def __len__(self) -> int:
        return len(self.regions)

    # ---- distances of (point, region) pairs ----

    def signed(self, k: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Signed distance (m) of positions ``p`` (n, 3) at times ``t`` (n,) to regions ``k``."""
        return Pairs(self, np.asarray(k, int)).signed(p, t)

    # ---- segments ----

    def candidates(self, seg: Segments, reach_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (segment index, region index) that may lie within ``reach_m`` (m).

        The index's x-y boxes, then the z ranges; moving and unbounded regions by their
        bounding balls at the segments' times (unbounded: always).
        """
        lo = np.minimum(seg.a, seg.b) - reach_m
        hi = np.maximum(seg.a, seg.b) + reach_m
        si, rj = np.empty(0, int), np.empty(0, int)
        if self._boxed.size and len(seg):
            # the index is asked about runs of QUERY_RUN consecutive segments (a box per
            # run: making the boxes cost more than the query), then each segment's own box
            # is tested: the same pairs as a box per segment
            n, g = len(seg), QUERY_RUN
            runs = -(-n // g)
            pad = np.r_[np.arange(n), np.full(runs * g - n, n - 1)]
            rlo, rhi = lo[pad].reshape(runs, g, 3).min(1), hi[pad].reshape(runs, g, 3).max(1)
            q = self._tree.query(box(rlo[:, 0], rlo[:, 1], rhi[:, 0], rhi[:, 1]))
            si = (q[0][:, None] * g + np.arange(g)).ravel()
            rj = np.repeat(self._boxed[q[1]], g)
            keep = si < n
            si, rj = si[keep], rj[keep]
            keep = (np.all(self.lo_xy[rj] <= hi[si, :2], axis=1)
                    & np.all(self.hi_xy[rj] >= lo[si, :2], axis=1)
                    & (self.z_lo[rj] <= hi[si, 2]) & (self.z_hi[rj] >= lo[si, 2]))
            si, rj = si[keep], rj[keep]
        if self._always.size and len(seg):
            s2, r2 = np.meshgrid(np.arange(len(seg)), self._always, indexing="ij")
            s2, r2 = s2.ravel(), r2.ravel()
            fin = np.isfinite(self.radius[r2])
            if fin.any():  # the segment against the region's ball, in the region's frame
                oa = seg.a[s2] - self.ref[r2] - (seg.t_a[s2] - self.t_ref[r2])[:, None] \
                    * self.velocity[r2]
                ob = seg.b[s2] - self.ref[r2] - (seg.t_b[s2] - self.t_ref[r2])[:, None] \
                    * self.velocity[r2]
                near = ~fin | (_origin_to_segment(oa, ob) - self.radius[r2] <= reach_m)
                s2, r2 = s2[near], r2[near]
            si, rj = np.concatenate([si, s2]), np.concatenate([rj, r2])
        return si, rj

    def nearest(self, seg: Segments, reach_m: float,
                iterations: int = GOLDEN_ITERATIONS) -> Nearest:
        """Least signed distance of each segment to any region within ``reach_m`` (m).

        Exact closed forms where the region has one (see the module), to 1e-6 of the
        segment's length below; ``inf`` where nothing is within the reach.
        """
        n = len(seg)
        best = np.full(n, np.inf)
        which = np.full(n, -1)
        exact = np.ones(n, bool)
        si, rj = self.candidates(seg, reach_m)
        if si.size == 0:
            return Nearest(best, which, exact)
        lo_val = self.segment_min(rj, seg.a[si], seg.b[si], seg.t_a[si], seg.t_b[si],
                                  reach_m, iterations)
        order = np.lexsort((lo_val, si))
        si, rj, lo_val = si[order], rj[order], lo_val[order]
        first = np.r_[True, si[1:] != si[:-1]]
        best[si[first]] = lo_val[first]
        which[si[first]] = rj[first]
        exact[si[first]] = self.kind[rj[first]] != "bound"
        return Nearest(best, which, exact)

    def per_region(self, seg: Segments, reach_m: float
                   ) -> list[tuple[int, float, int, bool]]:
        """The regions within ``reach_m`` (m) of some segment, nearest first.

        Each as ``(region, least signed distance (m), segment index, exact)``.
        """
        si, rj = self.candidates(seg, reach_m)
        if si.size == 0:
            return []
        val = self.segment_min(rj, seg.a[si], seg.b[si], seg.t_a[si], seg.t_b[si],
                               reach_m)
        order = np.lexsort((val, rj))
        si, rj, val = si[order], rj[order], val[order]
        first = np.r_[True, rj[1:] != rj[:-1]] & (val[:] < reach_m)
        out = [(int(r), float(v), int(i), self.kind[r] != "bound")
               for r, v, i in zip(rj[first], val[first], si[first], strict=True)]
        return sorted(out, key=lambda e: e[1])

    def segment_min(self, k: np.ndarray, a: np.ndarray, b: np.ndarray, t_a: np.ndarray,
                    t_b: np.ndarray, settle_m: float = np.inf,
                    iterations: int = GOLDEN_ITERATIONS) -> np.ndarray:
        """Lower bound (m) on the least signed distance along each segment to region ``k``.

        Pairs whose ends both lie beyond ``settle_m`` plus half the segment's length are
        settled by the ends (1-Lipschitz: no point of the segment is nearer than that);
        the others by golden-section search. The minimiser stays in the bracket, so
        either probe less the bracket's length (on the segment) bounds the minimum from
        below: a pair leaves the search once that bound reaches ``settle_m``, the others
        after ``iterations`` steps (the bracket shrinks 0.618-fold a step).
        """
        # the segment's length in the region's frame (a moving region's offset too is linear)
        length = np.linalg.norm(b - a - (t_b - t_a)[:, None] * self.velocity[k], axis=1)
        fa, fb = self.signed(k, a, t_a), self.signed(k, b, t_b)
        out = np.minimum(fa, fb) - 0.5 * length
        open_ = np.flatnonzero((out < settle_m) & (length > 0.0))
        out[length == 0.0] = fa[length == 0.0]
        if open_.size == 0:
            return out
        k, a, b = k[open_], a[open_], b[open_]
        t_a, t_b, length = t_a[open_], t_b[open_], length[open_]
        phi = (np.sqrt(5.0) - 1.0) / 2.0
        lo, hi = np.zeros(len(k)), np.ones(len(k))
        x1, x2 = hi - phi, lo + phi
        live = np.arange(len(k))
        pairs = Pairs(self, k)  # the regions' numbers gathered once, not every step

        def f(lam: np.ndarray) -> np.ndarray:
            return pairs.signed(a[live] + lam[:, None] * (b[live] - a[live]),
                                t_a[live] + lam * (t_b[live] - t_a[live]))

        f1, f2 = f(x1), f(x2)
        bound = out[open_]
        for _ in range(iterations):
            left = f1 <= f2  # the minimiser of a convex function lies in [lo, x2]
            hi = np.where(left, x2, hi)
            lo = np.where(left, lo, x1)
            xn = np.where(left, hi - phi * (hi - lo), lo + phi * (hi - lo))
            fn = f(xn)
            x1, x2, f1, f2 = (np.where(left, xn, x2), np.where(left, x1, xn),
                              np.where(left, fn, f2), np.where(left, f1, fn))
            # any probe in the bracket less the bracket's length bounds it from below
            floor = np.maximum(f1, f2) - (hi - lo) * length[live]
            bound[live] = floor
            keep = floor < settle_m  # the rest are settled beyond settle_m
            if not keep.any():
                break
            if keep.sum() < 0.7 * len(keep):  # gather again when a third has left
                live, lo, hi, x1, x2, f1, f2 = (v[keep] for v in (live, lo, hi, x1, x2,
                                                                   f1, f2))
                pairs = Pairs(self, k[live])
        out[open_] = bound
        return out

    def ray_segments(self, p: np.ndarray, v: np.ndarray, t0_s: float,
                     reach_m: float) -> Segments:
        """The half-line ``p + tau v`` (tau >= 0, s) as pieces, up to where nothing is near.

        Beyond the box of every fixed region (widened by ``reach_m``) no fixed region is
        within the reach; a moving region's ball is passed where the relative line leaves
        it. Pieces are at most :data:`RAY_PIECE_M` long.
        """
        p, v = np.asarray(p, float), np.asarray(v, float)
        speed = float(np.linalg.norm(v))
        if speed == 0.0:
            return Segments(p[None], p[None], np.array([t0_s]), np.array([t0_s]))
        tau = _leave_box(p, v, self.scene_lo - reach_m, self.scene_hi + reach_m)
        for k in self._always.tolist():
            w = v - self.velocity[k]
            o = p - self.ref[k] - (t0_s - self.t_ref[k]) * self.velocity[k]
            ww = float(w @ w)
            if not np.isfinite(self.radius[k]) or ww == 0.0:
                tau = max(tau, RAY_FAR_M / speed)
                continue
            s = max(0.0, -float(o @ w) / ww)  # closest approach, then out of the ball
            tau = max(tau, s + (self.radius[k] + reach_m) / np.sqrt(ww))
        tau = min(tau, RAY_FAR_M / speed)
        n = max(1, int(np.ceil(tau * speed / RAY_PIECE_M)))
        s = np.linspace(0.0, tau, n + 1)
        pts = p + s[:, None] * v
        return Segments(pts[:-1], pts[1:], t0_s + s[:-1], t0_s + s[1:])


def _origin_to_segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    lam = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + lam[:, None] * d, axis=1)


def _leave_box(p: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Time (s) after which ``p + tau v`` is outside the box ``[lo, hi]`` for good."""
    out = np.inf
    for i in range(3):
        if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            continue
        if v[i] == 0.0:
            if p[i] < lo[i] or p[i] > hi[i]:
                return 0.0
            continue
        t1, t2 = (lo[i] - p[i]) / v[i], (hi[i] - p[i]) / v[i]
        out = min(out, max(t1, t2))
    return max(out, 0.0) if np.isfinite(out) else RAY_FAR_M / max(np.linalg.norm(v), 1e-9)




def chord_distances(region: Region, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """Signed distances (m) of segments ``[a_k, b_k]`` (n, 3) from a region, without cvxpy.

    ``a`` and ``b`` are offsets from the region's reference point in its own frame (where
    it is at each end's time). Each value is a lower bound to 6e-7 of its segment's length
    (the golden-section bracket: see the module); exact (True) where the region has a
    closed form, a lower bound where it is a ``bound`` region.
    """
    still = Region(region.name, np.zeros(3), region.parts, radius_m=region.radius_m)
    c = Clearance([still])
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    zeros = np.zeros(len(a))
    return c.segment_min(np.zeros(len(a), int), a, b, zeros, zeros), bool(c.kind[0] != "bound")


def ray_distance(region: Region, p: np.ndarray, v: np.ndarray, t0_s: float,
                 reach_m: float) -> tuple[float, bool]:
    """Least signed distance (m) of the half-line ``p + tau v`` (tau >= 0, s) from a region.

    Without cvxpy: along the ray's pieces (a lower bound to 6e-7 of a piece), and whether
    that is the distance: False for a ``bound`` region (its lower bound), and where
    nothing is within ``reach_m`` (the value is then ``reach_m``, a bound).
    """
    c = Clearance([region])
    near = c.nearest(c.ray_segments(p, v, t0_s, reach_m), reach_m)
    d = float(near.distance_m.min())
    if not np.isfinite(d):  # nothing within the reach: the reach is a bound, not a distance
        return reach_m, False
    return d, bool(c.kind[0] != "bound")
