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
             alpha: float, **kw: Any) -> None:
    """One PV's footprint (a prism's) or shadow in the plan view, where it is at ``t_s``."""
    outline = prism_outline(pv, t_s)
    if outline is not None:
        xy = np.vstack([outline[0], outline[0][:1]])
    else:
        X, Y, _ = pv_surface(pv, lo, hi, t_s)
        xy = _hull_2d(np.column_stack([X.ravel(), Y.ravel()]))
    plan.fill(xy[:, 0], xy[:, 1], color="tab:red", alpha=alpha, lw=0.5, edgecolor="darkred",
              **kw)


def draw_views(plan, profile, pvs: list[dict[str, Any]], radii: dict[str, float],
           lo: np.ndarray, hi: np.ndarray, track: np.ndarray | None = None,
           track_t: np.ndarray | None = None,
           closest: dict[str, float] | None = None) -> None:
    """The plan view's PVs and the profile's sections of them.

    A prism's footprint, any other PV's shadow; under ``track`` (points (n, 3), m), the
    vertical extent of each PV it passes over. With the track's times ``track_t`` (s), a
    moving PV is drawn where it is when it comes closest (labelled with that time), faintly
    where it is at the track's start and end, with its centre's path; the profile shows
    its section under each track point at the time the aircraft is there. ``closest``:
    :func:`closest_times` of the track, when the caller has them already.
    """
    if closest is None:
        closest = ({} if track is None or track_t is None
                   else closest_times(pvs, track, track_t))
    for pv in pvs:
        name = pv["name"]
        if name not in closest:
            _plan_pv(plan, pv, lo, hi, 0.0, 0.25 if prism_outline(pv) is not None else 0.2)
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
    """A cross at the track's point at ``t_s`` (s) in the plan and the profile, labelled."""
    p = np.array([np.interp(t_s, track_t, track[:, k]) for k in range(3)])
    u = float(np.interp(t_s, track_t, along(track)))
    for ax, xy in ((plan, p[:2]), (profile, (u, p[2]))):
        ax.plot(*xy, marker="x", color="k", ms=7, mew=1.5)
        ax.annotate(text, xy, fontsize=7, xytext=(5, -10), textcoords="offset points")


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
