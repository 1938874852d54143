"""Paper-style figures (Figs. 7-12) of result and episode records, with matplotlib.

A 3-D view fitted to the paths and the PVs near them (short axes stretched by a stated
whole factor, :func:`stretch_3d`), with
the PVs (polytopes with flat faces and edges), the reference, the avoidance trajectory and
its dashed terminal ray; under it the plan view (x-y) and the vertical profile (altitude
against distance flown); beside them the state and input panels over time with their
bounds (dotted) and a legend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.plot.ground import draw_ground, grid_of, heights_under, is_terrain
from avoidopt.plot.scene import (
    clear_axis_labels,
    column_half_width,
    draw_pvs,
    legend,
    set_box,
    spread_labels,
)
from avoidopt.plot.views import (
    along,
    closest_times,
    dense_points,
    dense_times,
    draw_views,
    label_exaggeration,
    mark_closest,
    near_names,
)

RAY_SECONDS = 15.0
"""Length of the drawn terminal ray, in seconds of flight."""

_STATE_PANELS = [("xc", "$x_c$ (m)", 1.0), ("yc", "$y_c$ (m)", 1.0),
                 ("zc", "altitude $z_c$ (m)", 1.0),
                 ("gamma", r"flight-path angle $\gamma$ (deg)", 180 / np.pi),
                 ("chi", r"heading $\chi$ (deg)", 180 / np.pi),
                 ("V", "airspeed $V$ (m/s)", 1.0)]
_INPUT_PANELS = [("alpha", r"angle of attack $\alpha$ (deg)", 180 / np.pi),
                 ("mu", r"bank $\mu$ (deg)", 180 / np.pi), ("throttle", "throttle", 1.0)]
_STATE_INDEX = {"xc": 0, "yc": 1, "zc": 2, "gamma": 3, "chi": 4, "V": 5}
_INPUT_INDEX = {"alpha": 0, "mu": 1, "throttle": 2}


def pyplot() -> Any:
    """``matplotlib.pyplot``, on the Agg backend unless a notebook's is in use."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline",
                                                  "widget", "ipympl"):
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _figure():
    plt = pyplot()
    fig = plt.figure(figsize=(18, 9), layout="constrained")
    grid = fig.add_gridspec(3, 5, width_ratios=[1.3, 1.3, 1, 1, 1])
    ax3 = fig.add_subplot(grid[:2, :2], projection="3d")
    plan, profile = fig.add_subplot(grid[2, 0]), fig.add_subplot(grid[2, 1])
    panels = [fig.add_subplot(grid[r, 2 + c]) for r in range(3) for c in range(3)]
    return fig, ax3, (plan, profile), panels


def _box(points: np.ndarray, pvs: list[dict[str, Any]], radii: dict[str, float]
         ) -> tuple[np.ndarray, np.ndarray]:
    """A box around the paths and the bounded parts of the PVs they pass near.

    From the ground to a tenth above the highest point; PVs within a tenth of the
    paths' extent (or overlapping it) widen it by their bounding box, but not beyond
    twice the paths' extent (a tower's infinite height, a far building).
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = max(float(np.max(hi - lo)), 200.0)
    near_lo, near_hi = lo - 0.1 * span, hi + 0.1 * span
    for pv in pvs:
        c, r = np.asarray(pv["center"], float), radii[pv["name"]]
        half = np.full(3, r) if np.isfinite(r) else column_half_width(pv)
        if half is not None and np.all(c + half >= near_lo) and np.all(c - half <= near_hi):
            k = np.isfinite(half)  # a column widens x and y, not the altitude
            lo[k], hi[k] = np.minimum(lo, c - half)[k], np.maximum(hi, c + half)[k]
    lo = np.maximum(lo, near_lo - span)
    hi = np.minimum(hi, near_hi + span)
    pad = 0.05 * float(np.max(hi - lo))
    top = max(hi[2], float(points[:, 2].max()))
    lo, hi = lo - pad, hi + pad
    # upwards a tenth of the height (a long flat view gets no tall margin of its length)
    lo[2], hi[2] = 0.0, top + max(0.1 * top, 20.0)
    return lo, hi


def _radii(pvs: list[dict[str, Any]]) -> dict[str, float]:
    """Each PV's bounding radius (m), as its record gives it (``radius_m``).

    Inf for an unbounded PV, or in a record from before the radius was written.
    """
    return {pv["name"]: float("inf") if pv.get("radius_m") is None else float(pv["radius_m"])
            for pv in pvs}


def _ray(x_N: np.ndarray, lo: np.ndarray | None = None,
         hi: np.ndarray | None = None) -> np.ndarray:
    """The terminal ray from ``x_N``: :data:`RAY_SECONDS` of flight, cut at the box."""
    g, c, V = x_N[3], x_N[4], x_N[5]
    v = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    s = RAY_SECONDS
    if lo is not None and hi is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            exit_s = np.where(v > 0, (hi - x_N[:3]) / v, np.where(v < 0, (lo - x_N[:3]) / v,
                                                                   np.inf))
        s = float(np.clip(np.min(exit_s), 0.0, RAY_SECONDS))
    return np.vstack([x_N[:3], x_N[:3] + s * v])


def _clearance_title(record: dict[str, Any]) -> str:
    cl = (record.get("certificate") or {}).get("clearance") or {}
    if "achieved_m" not in cl:
        return ""
    summary = record.get("pv_summary")
    listed = [pv for pv in record["prohibited_volumes"] if not is_terrain(pv)]
    cells = (len(record["prohibited_volumes"]) - len(listed)
             + (summary.get("terrain_cells") or 0 if isinstance(summary, dict) else 0))
    drawn = (f"\nPVs drawn: the {len(listed)} nearest the plan; "
             f"{summary.get('count')} more, each at least "
             f"{summary.get('closest_m', float('nan')):.0f} m from it, not drawn"
             if isinstance(summary, dict) and (listed or summary.get("count")) else "")
    if cells:
        ground = f"({cells} cells) drawn from its raster"
        drawn = f"{drawn}; terrain {ground}" if drawn else f"\nTerrain {ground}"
    return (f"; clearance {cl['achieved_m']:.1f} m (asked {cl['margin_m']:.1f} m), "
            f"certificate {'passed' if record['certificate']['passed'] else 'FAILED'}" + drawn)


def _closest_pv(record: dict[str, Any]) -> tuple[float, str] | None:
    """When (s) the plan comes closest to the PV that limits its clearance, and a label."""
    import re

    pvs = ((record.get("certificate") or {}).get("clearance") or {}).get("pvs") or {}
    if not pvs:
        return None
    name, c = min(pvs.items(), key=lambda kv: kv[1].get("min_m", np.inf))
    at = re.search(r"t = ([-0-9.e]+) s", str(c.get("where", "")))
    if at is None or not np.isfinite(c.get("min_m", np.nan)):
        return None
    return float(at.group(1)), f"closest {c['min_m']:.1f} m ({name})"


def _bounds(ax, t: np.ndarray, lim: dict[str, Any] | None, values: np.ndarray, n: int,
            scale: float, kind: str) -> None:
    """Dotted bounds of component ``n``; an altitude ceiling far above the data is left out.

    Drawn as steps, not ramps: a state's bound holds at its node (the step is centred on
    it: the terminal bound over the last half interval), an input's over its interval.
    """
    if lim is None:
        return
    lo = np.array([np.nan if r[n] is None else r[n] for r in lim[f"{kind}_lb"]], float)
    hi = np.array([np.nan if r[n] is None else r[n] for r in lim[f"{kind}_ub"]], float)
    m = min(len(t), len(lo))
    for b in (lo, hi):
        shown = b[:m][np.isfinite(b[:m])]
        far = kind == "x" and n == 2 and shown.size and shown.min() > 3 * float(np.max(values))
        if shown.size and not far:
            ax.step(t[:m], scale * b[:m], where="mid" if kind == "x" else "post",
                    color="grey", ls=":", lw=1)


def plot_result(record: dict[str, Any], path: str | Path | None = None):
    """The figure of one solve (``result.json``); written to ``path`` when given."""
    fig, ax3, (plan, profile), panels = _figure()
    tr, ref = record["trajectory"], record["reference"]
    x = np.column_stack([tr[k] for k in _STATE_INDEX])
    xr = np.column_stack([ref[k] for k in _STATE_INDEX])
    t = np.asarray(tr["t"], float)
    grid = grid_of(record)  # terrain: drawn from its raster, not as cells
    pvs = [pv for pv in record["prohibited_volumes"] if grid is None or not is_terrain(pv)]
    radii = _radii(pvs)
    # the view holds the first stretch of the terminal ray seen from above (a quarter of
    # the flight's length, at the last node's altitude: a climbing ray does not make the
    # view tall), so the PVs the ray passes near are in it too
    first = _ray(x[-1])
    length = float(np.linalg.norm(first[1] - first[0]))
    ahead = first[0] + (first[1] - first[0]) * min(1.0, 0.25 * along(x)[-1] / max(length, 1e-9))
    ahead[2] = x[-1, 2]
    lo, hi = _box(np.vstack([x[:, :3], xr[:, :3], ahead]), pvs, radii)
    if grid is not None:  # from just under the lowest ground in view
        lo[2] = max(0.0, float(np.nanmin(heights_under(*grid, x[:, :2]))) - 100.0)
    ray = _ray(x[-1], lo, hi)
    dense = dense_points(x[:, :3])
    closest = closest_times(pvs, dense, dense_times(t))  # as the plan view
    near = near_names(pvs, radii, np.vstack([dense, xr[:, :3]]))
    draw_pvs(ax3, pvs, radii, lo, hi, 0.0, float(t[-1]), closest, near)
    ax3.plot(*xr[:, :3].T, color="0.55", lw=1.5, label="reference (input held)")
    ax3.plot(*x[:, :3].T, color="tab:blue", lw=2, marker=".", ms=3, label="avoidance plan")
    ax3.plot(*ray.T, color="tab:blue", ls="--", lw=1.2, label="terminal ray")
    set_box(ax3, lo, hi)
    legend(ax3, pvs, near)
    draw_views(plan, profile, pvs, radii, lo, hi, dense, dense_times(t), closest, near)
    if grid is not None:
        draw_ground(ax3, plan, profile, grid, lo, hi, dense, along(dense))
        profile.set_ylim(lo[2], hi[2])
    for view, a, b in ((plan, 0, 1), (profile, None, 2)):
        for pts, style in ((xr, dict(color="0.55", lw=1.5)), (x, dict(color="tab:blue", lw=2)),
                           (ray, dict(color="tab:blue", ls="--", lw=1.2))):
            u = along(pts) + (along(x)[-1] if pts is ray else 0.0) if a is None else pts[:, a]
            view.plot(u, pts[:, b], **style)
    lim = record.get("limits")
    for ax, (key, label, scale) in zip(panels[:6], _STATE_PANELS, strict=True):
        ax.plot(t, scale * np.asarray(ref[key]), color="0.55", lw=1, label="reference")
        ax.plot(t, scale * np.asarray(tr[key]), color="tab:blue", label="plan")
        _bounds(ax, t, lim, np.asarray(tr[key]), _STATE_INDEX[key], scale, "x")
        _label(ax, label, key)
    for ax, (key, label, scale) in zip(panels[6:], _INPUT_PANELS, strict=True):
        ax.step(t, scale * np.asarray(tr[key]), where="post", color="tab:blue", label="plan")
        _bounds(ax, t, lim, np.asarray(tr[key]), _INPUT_INDEX[key], scale, "u")
        _label(ax, label, key)
        ax.set_xlabel("t (s)")
    panels[0].legend(fontsize=7)
    near = _closest_pv(record)
    if near is not None:
        mark_closest(plan, profile, x[:, :3], t, *near)
    label_exaggeration(fig, plan, profile)
    fig.suptitle(f"{record['scenario']['name']}: {record['status']}, {record['iterations']} "
                 f"iterations, {record['timings']['solve_s']:.3f} s"
                 + _clearance_title(record))
    clear_axis_labels(fig, ax3)
    spread_labels(fig, ax3)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _label(ax, label: str, key: str) -> None:
    """The panel's label, and a y range of at least 1 m, deg or m/s (0.01 of throttle).

    A straight flight's y_c drifts by micrometres: drawn at its own scale, that residue
    would fill the panel.
    """
    ax.set_ylabel(label)
    lo, hi = ax.get_ylim()
    least = 0.01 if key == "throttle" else 1.0
    if hi - lo < least:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * least, mid + 0.5 * least)


def _by_mode(ax, u: np.ndarray, v: np.ndarray, override: np.ndarray, **kw: Any) -> None:
    """``v`` against ``u``: grey where the pilot flies, blue where the override does."""
    ax.plot(u, np.where(override, np.nan, v), color="0.4", lw=1.6, label="pilot", **kw)
    ax.plot(u, np.where(override, v, np.nan), color="tab:blue", lw=2, label="override", **kw)


def plot_episode(record: dict[str, Any], path: str | Path | None = None):
    """The figure of a receding-horizon episode (``episode.json``)."""
    fig, ax3, (plan, profile), panels = _figure()
    f = record["flown"]
    t = np.asarray(f["t"], float)
    x = np.column_stack([f[k] for k in _STATE_INDEX])
    override = np.asarray(f["mode"]) == "override"
    plans = [np.column_stack([p["nodes"][k] for k in ("xc", "yc", "zc")])
             for p in record.get("plans", [])]
    pvs = record["prohibited_volumes"]
    radii = _radii(pvs)
    lo, hi = _box(np.vstack([x[:, :3], *plans]) if plans else x[:, :3], pvs, radii)
    trig = record.get("trigger_time_s")
    closest = closest_times(pvs, x[:, :3], t)
    near = near_names(pvs, radii, np.vstack([x[:, :3], *plans]))
    draw_pvs(ax3, pvs, radii, lo, hi, trig or 0.0, float(t[-1]), closest, near)
    for n, p in enumerate(plans):
        ax3.plot(*p.T, color="tab:orange", lw=1, ls="--", label="plans" if n == 0 else None)
    pilot = np.where(override, np.nan, 1.0)[:, None] * x[:, :3]
    over = np.where(override, 1.0, np.nan)[:, None] * x[:, :3]
    ax3.plot(*pilot.T, color="0.4", lw=1.8, label="pilot")
    ax3.plot(*over.T, color="tab:blue", lw=2.2, label="override")
    k = None if trig is None else min(int(np.searchsorted(t, trig)), len(t) - 1)
    if k is not None:
        ax3.scatter(*x[k, :3], color="k", s=30, label=f"trigger {trig:.1f} s")
    set_box(ax3, lo, hi)
    legend(ax3, pvs, near)
    draw_views(plan, profile, pvs, radii, lo, hi, x[:, :3], t, closest, near)
    _by_mode(plan, x[:, 0], x[:, 1], override)
    _by_mode(profile, along(x), x[:, 2], override)
    for p in plans:
        plan.plot(p[:, 0], p[:, 1], color="tab:orange", lw=1, ls="--")
    nominal = record.get("bounds")  # the scenario's bounds, the same at every sample
    lim = None if nominal is None else {k: [v] * len(t) for k, v in nominal.items()}
    for ax, (key, label, scale) in zip(panels[:6], _STATE_PANELS, strict=True):
        _by_mode(ax, t, scale * np.asarray(f[key]), override)
        _bounds(ax, t, lim, np.asarray(f[key]), _STATE_INDEX[key], scale, "x")
        _label(ax, label, key)
    for ax, (key, label, scale) in zip(panels[6:], _INPUT_PANELS, strict=True):
        _by_mode(ax, t, scale * np.asarray(f[key]), override)
        _bounds(ax, t, lim, np.asarray(f[key]), _INPUT_INDEX[key], scale, "u")
        _label(ax, label, key)
        ax.set_xlabel("t (s)")
    for ax in panels:
        if trig is not None:
            ax.axvline(trig, color="k", lw=0.8, ls="--")
    panels[0].legend(fontsize=7)
    mg = record.get("min_gauge") or {}
    cl = record.get("clearance")
    if cl and cl.get("t_s") is not None:
        mark_closest(plan, profile, x[:, :3], t, float(cl["t_s"]),
                     f"closest {cl['min_m']:.1f} m ({cl['pv']})")
    label_exaggeration(fig, plan, profile)
    closest = (f"closest {cl['min_m']:.1f} m ({cl['pv'] or '-'}; {cl['margin_m']:.1f} m "
               f"asked)" if cl else f"smallest flown gauge "
               f"{mg.get('min_gauge', float('nan')):.4f} ({mg.get('pv', '-')})")
    fig.suptitle(f"{record['scenario']['name']} episode: trigger "
                 f"{'none' if trig is None else f'{trig:.1f} s'}, {record['solves']['count']} "
                 f"solves, {'safe' if record.get('safe') else 'NOT SAFE'}; {closest}")
    clear_axis_labels(fig, ax3)
    spread_labels(fig, ax3)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_record(record: dict[str, Any], path: str | Path | None = None):
    """``plot_result`` or ``plot_episode``, whichever the record is."""
    if record.get("kind") == "episode":
        return plot_episode(record, path)
    return plot_result(record, path)
