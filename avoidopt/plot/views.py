"""The plan view and the vertical profile: PVs from above and their sections under a track.

Moving PVs are drawn where they are when they come closest, with the time said.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.plot.surfaces import prism_outline, pv_surface


def along(p: np.ndarray) -> np.ndarray:
    """Horizontal distance flown (m) at each point of a path."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))])


def dense_points(p: np.ndarray, per_segment: int = 6) -> np.ndarray:
    """Points along a path's chords, ``per_segment`` to each."""
    s = np.linspace(0.0, 1.0, per_segment, endpoint=False)
    pts = (p[:-1, None] + s[None, :, None] * np.diff(p, axis=0)[:, None]).reshape(-1, 3)
    return np.vstack([pts, p[-1:]])


def dense_times(t: np.ndarray, per_segment: int = 6) -> np.ndarray:
    """The times of :func:`dense_points`'s points (s)."""
    s = np.linspace(0.0, 1.0, per_segment, endpoint=False)
    return np.concatenate([(t[:-1, None] + s[None, :] * np.diff(t)[:, None]).ravel(), t[-1:]])


def _hull_2d(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    return points[np.r_[hull.vertices, hull.vertices[:1]]]


NEAR_M = 100.0
"""A PV whose bounding ball comes this close (m) to the plan is drawn in red; the rest of
the scene in grey (a district in one red is a mass in which nothing can be read). In the
profile, a building this close beside the track is drawn as a grey silhouette."""


def near_names(pvs: list[dict[str, Any]], radii: dict[str, float], track: np.ndarray,
               reach_m: float = NEAR_M) -> set[str]:
    """PVs that come within ``reach_m`` (m) of the track points.

    A building by its distance (its footprint's from above, with the gap above its roof
    or below its base); any other PV by its bounding ball. Moving and unbounded PVs are
    always near.
    """
    from shapely import Polygon, distance, points

    where = points(track[:, :2])

    def close(pv: dict[str, Any]) -> bool:
        c, r = np.asarray(pv["center"], float), radii[pv["name"]]
        if _moving(pv):
            return True
        outline = prism_outline(pv)
        if outline is None:
            return not np.isfinite(r) or (
                float(np.min(np.linalg.norm(track - c, axis=1))) - r <= reach_m)
        corners, base, roof = outline
        mid = corners.mean(axis=0)
        if (float(np.min(np.linalg.norm(track[:, :2] - mid, axis=1)))
                > float(np.linalg.norm(corners - mid, axis=1).max()) + reach_m):
            return False
        gap_z = np.maximum(0.0, np.maximum(base - track[:, 2], track[:, 2] - roof))
        gap = np.hypot(distance(where, Polygon(corners)), gap_z)
        return float(gap.min()) <= reach_m

    return {pv["name"] for pv in pvs if close(pv)}


def _beside(profile, pvs: list[dict[str, Any]], track: np.ndarray, u: np.ndarray) -> None:
    """Grey silhouettes of the buildings within :data:`NEAR_M` beside the track.

    Where a prism's footprint is that close to a track point (seen from above), its base
    to roof at that point's distance flown: the street the flight runs along, not only
    the sections under it.
    """
    from shapely import Polygon, distance, points

    where = points(track[:, :2])
    drawn = False
    for pv in pvs:
        outline = prism_outline(pv)
        if outline is None or _moving(pv):
            continue
        corners = outline[0]
        mid = corners.mean(axis=0)
        reach = float(np.linalg.norm(corners - mid, axis=1).max()) + NEAR_M
        if float(np.min(np.linalg.norm(track[:, :2] - mid, axis=1))) > reach:
            continue
        close = distance(where, Polygon(outline[0])) <= NEAR_M
        if close.any():
            profile.fill_between(u, np.where(close, outline[1], np.nan),
                                 np.where(close, outline[2], np.nan), color="0.5", alpha=0.12,
                                 lw=0)
            drawn = True
    if drawn:
        profile.text(0.99, 0.01, f"grey: buildings within {NEAR_M:.0f} m beside the track",
                     fontsize=7, color="0.35", ha="right", va="bottom",
                     transform=profile.transAxes)


def _moving(pv: dict[str, Any]) -> bool:
    return bool(np.any(np.asarray(pv.get("velocity", [0, 0, 0]), float)))


def closest_times(pvs: list[dict[str, Any]], track: np.ndarray,
                  track_t: np.ndarray) -> dict[str, float]:
    """For each moving PV, the time (s) of the track's point of least gauge against it.

    ``track`` (n, 3) m, at times ``track_t`` (n,) s on the record's clock: where the PV
    is worth drawing, the moment it comes closest.
    """
    from avoidopt.verify.gauge import pv_gauge

    return {pv["name"]: float(track_t[int(np.argmin(pv_gauge(pv, track, track_t)))])
            for pv in pvs if _moving(pv)}


def _plan_pv(plan, pv: dict[str, Any], lo: np.ndarray, hi: np.ndarray, t_s: float,
             alpha: float, tone: str = "tab:red", **kw: Any) -> None:
    """One PV's footprint (a prism's) or shadow in the plan view, where it is at ``t_s``."""
    outline = prism_outline(pv, t_s)
    if outline is not None:
        xy = np.vstack([outline[0], outline[0][:1]])
    else:
        X, Y, _ = pv_surface(pv, lo, hi, t_s)
        xy = _hull_2d(np.column_stack([X.ravel(), Y.ravel()]))
    plan.fill(xy[:, 0], xy[:, 1], color=tone, alpha=alpha, lw=0.5,
              edgecolor="darkred" if tone == "tab:red" else "0.45", **kw)


def draw_views(plan, profile, pvs: list[dict[str, Any]], radii: dict[str, float],
           lo: np.ndarray, hi: np.ndarray, track: np.ndarray | None = None,
           track_t: np.ndarray | None = None,
           closest: dict[str, float] | None = None, near: set[str] | None = None) -> None:
    """The plan view's PVs and the profile's sections of them.

    A prism's footprint, any other PV's shadow; under ``track`` (points (n, 3), m), the
    vertical extent of each PV it passes over. With the track's times ``track_t`` (s), a
    moving PV is drawn where it is when it comes closest (labelled with that time), faintly
    where it is at the track's start and end, with its centre's path; the profile shows
    its section under each track point at the time the aircraft is there. ``closest``:
    :func:`closest_times` of the track, when the caller has them already. ``near``
    (:func:`near_names`): the PVs drawn in red; the others grey.
    """
    if closest is None:
        closest = ({} if track is None or track_t is None
                   else closest_times(pvs, track, track_t))
    for pv in pvs:
        name = pv["name"]
        if name not in closest:
            tone = "tab:red" if near is None or name in near else "0.6"
            _plan_pv(plan, pv, lo, hi, 0.0, 0.25 if prism_outline(pv) is not None else 0.2,
                     tone)
            continue
        assert track_t is not None
        tc = closest[name]
        for t_s in (float(track_t[0]), float(track_t[-1])):
            _plan_pv(plan, pv, lo, hi, t_s, 0.06, ls=":")
        _plan_pv(plan, pv, lo, hi, tc, 0.35)
        c, v = np.asarray(pv["center"], float), np.asarray(pv["velocity"], float)
        path = c + np.outer([track_t[0], track_t[-1]], v)
        plan.plot(path[:, 0], path[:, 1], color="darkred", lw=0.8, ls=":")
        at = c + tc * v
        plan.annotate(f"{name} at {tc:.1f} s", at[:2], fontsize=7, color="darkred",
                      xytext=(4, 4), textcoords="offset points")
    plan.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="$x_c$ (m)",
             ylabel="$y_c$ (m)", title="plan view")
    if track is not None:  # the PVs' sections under the track, at its points
        from avoidopt.verify.gauge import pv_gauge

        u = along(track)
        _beside(profile, pvs, track, u)
        z = np.linspace(lo[2], hi[2], 120)
        tt = np.zeros(len(track)) if track_t is None else np.asarray(track_t, float)
        for pv in pvs:
            c, r = np.asarray(pv["center"], float), radii[pv["name"]]
            when = tt if pv["name"] in closest else np.zeros(len(track))
            centres = c + when[:, None] * np.asarray(pv.get("velocity", [0, 0, 0]), float)
            gap = np.linalg.norm(track[:, :2] - centres[:, :2], axis=1)
            if np.isfinite(r) and gap.min() > r:
                continue  # the track passes clear of it, seen from above
            pts = np.concatenate([np.repeat(track[:, None, :2], len(z), axis=1),
                                  np.broadcast_to(z[None, :, None], (len(track), len(z), 1))],
                                 axis=2)
            inside = (pv_gauge(pv, pts, np.repeat(when[:, None], len(z), axis=1)) < 1.0)
            if inside.any():
                zlo = np.where(inside.any(axis=1), z[np.argmax(inside, axis=1)], np.nan)
                zhi = np.where(inside.any(axis=1),
                               z[len(z) - 1 - np.argmax(inside[:, ::-1], axis=1)], np.nan)
                profile.fill_between(u, zlo, zhi, color="tab:red", alpha=0.25, lw=0)
    profile.set(xlabel="distance flown (m)", ylabel="altitude (m)", title="vertical profile")
    if closest:
        profile.text(0.01, 0.01, "moving PVs: as the aircraft passes", fontsize=7,
                     transform=profile.transAxes, color="darkred")


def mark_closest(plan, profile, track: np.ndarray, track_t: np.ndarray, t_s: float,
                 text: str) -> None:
    """A cross at the track's point at ``t_s`` (s) in the plan and the profile, labelled.

    The label is the panel's caption (top left, on a pale box), not beside the cross: a
    name beside it ran off the panel or over the track.
    """
    p = np.array([np.interp(t_s, track_t, track[:, k]) for k in range(3)])
    u = float(np.interp(t_s, track_t, along(track)))
    for ax, xy in ((plan, p[:2]), (profile, (u, p[2]))):
        ax.plot(*xy, marker="x", color="k", ms=7, mew=1.5)
        ax.text(0.01, 0.99, text, fontsize=7, ha="left", va="top",
                transform=ax.transAxes,
                bbox=dict(facecolor="white", alpha=0.7, edgecolor="none", pad=1.0))


def label_exaggeration(fig, plan, profile) -> None:
    """Say on each view's y axis how far its scale is stretched against its x axis.

    The views are drawn to fill their panels, not to scale: a 40 m sidestep in a 3 km plan
    would be a hairline. The y labels say the stretch (``lateral scale x12``).
    """
    fig.get_layout_engine().execute(fig)
    w, h = fig.get_size_inches()
    for ax, what in ((plan, "$y_c$ (m); lateral"), (profile, "altitude (m); vertical")):
        box = ax.get_position()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        ratio = ((x1 - x0) / (box.width * w)) / ((y1 - y0) / (box.height * h))
        if ratio > 1.5:
            ax.set_ylabel(f"{what} scale x{ratio:.0f}")
