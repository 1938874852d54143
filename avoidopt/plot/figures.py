"""Paper-style figures (Figs. 7-12) of result and episode records, with matplotlib.

A 3-D view at equal scale on every axis, fitted to the paths and the PVs near them, with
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
from avoidopt.plot.surfaces import polytope_faces, prism_outline, pv_surface
from avoidopt.plot.views import (
    along,
    closest_times,
    dense_points,
    dense_times,
    draw_views,
    label_exaggeration,
    mark_closest,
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
        half = np.full(3, r) if np.isfinite(r) else _column_half_width(pv)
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


def _atom_radius(H: np.ndarray, norm: str) -> float:
    """Radius (m) of ``||H d||_q <= 1``: ``rows^max(0, 1/2 - 1/q) / sigma_min(H)``, or inf."""
    smallest = float(np.linalg.svd(H, compute_uv=False).min())
    if smallest <= 0:
        return float("inf")
    return H.shape[0] ** max(0.0, 0.5 - 1.0 / float(norm)) / smallest


def _column_half_width(pv: dict[str, Any]) -> np.ndarray | None:
    """Half-widths (m) of an unbounded vertical column (an infinite cylinder) about its centre.

    One norm atom with no z in it, ``||H_xy d_xy||_q <= 1``: its x-y extent as in
    :func:`_atom_radius`, infinite upwards and downwards. None for any other unbounded PV.
    """
    atoms = pv.get("atoms", [])
    if len(atoms) != 1 or atoms[0].get("norm") == "halfspace":
        return None
    H = np.asarray(atoms[0]["H"], float)
    if H.shape[1] != 3 or np.any(H[:, 2] != 0.0) or H.shape[0] < 2:
        return None
    r = _atom_radius(H[:, :2], atoms[0]["norm"])
    return None if not np.isfinite(r) else np.array([r, r, np.inf])


def _radii(pvs: list[dict[str, Any]]) -> dict[str, float]:
    """Each PV's bounding radius (m), as its record gives it (``radius_m``).

    Inf for an unbounded PV, or in a record from before the radius was written.
    """
    return {pv["name"]: float("inf") if pv.get("radius_m") is None else float(pv["radius_m"])
            for pv in pvs}


def _draw_pvs(ax, pvs: list[dict[str, Any]], radii: dict[str, float], lo: np.ndarray,
              hi: np.ndarray,
              t_s: float = 0.0, t_end_s: float | None = None,
              t_closest: dict[str, float] | None = None) -> None:
    """PV surfaces at ``t_s``; a moving PV also at its closest approach, with its track."""
    named: set[str] = set()
    for pv in pvs:
        c = np.asarray(pv["center"], float)
        v = np.asarray(pv.get("velocity", [0, 0, 0]), float)
        r = radii[pv["name"]]
        column = None if np.isfinite(r) else _column_half_width(pv)
        reach = r if np.isfinite(r) else 2 * (hi - lo)  # an unbounded one: the old margin
        if column is not None:  # an infinite cylinder: its x-y extent, any altitude
            reach = np.where(np.isfinite(column), column, reach)
        moving = bool(np.any(v)) and t_end_s is not None
        seen = [c + t_s * v] + ([c + (t_closest or {})[pv["name"]] * v]
                                if moving and pv["name"] in (t_closest or {}) else [])
        if all(np.any(p + reach < lo) or np.any(p - reach > hi) for p in seen):
            continue  # outside the view, now and when closest
        outline = prism_outline(pv, t_s)
        faces = None if outline is not None else polytope_faces(pv, t_s)
        if outline is not None:  # a building: its footprint extruded, as it is
            _draw_prism(ax, *outline, alpha=0.12 if moving else 0.25)
        elif faces is not None:  # a polytope: its flat faces and edges
            _draw_faces(ax, *faces, alpha=0.12 if moving else 0.25)
        else:
            X, Y, Z = pv_surface(pv, lo, hi, t_s)
            ax.plot_surface(X, Y, Z, color="tab:red", alpha=0.12 if moving else 0.25,
                            linewidth=0, shade=True)
        at = np.clip(c + t_s * v, lo, hi)  # an infinite column's centre lies on the ground
        label = building_name(pv["name"])  # one label a building, not one a split piece
        if len(pvs) <= 30 and np.allclose(at[:2], (c + t_s * v)[:2]) and label not in named:
            ax.text(*at, label, fontsize=7, color="darkred")  # a city's would hide it
            named.add(label)
        if moving:
            track = c + np.outer(np.linspace(t_s, t_end_s, 20), v)
            ax.plot(*track.T, color="darkred", lw=1, ls=":")
            tc = (t_closest or {}).get(pv["name"])
            if tc is not None:
                X, Y, Z = pv_surface(pv, lo, hi, tc)
                ax.plot_surface(X, Y, Z, color="tab:red", alpha=0.35, linewidth=0, shade=True)
                ax.text(*(c + tc * v), f"{pv['name']} at {tc:.1f} s", fontsize=7,
                        color="darkred")


def building_name(name: str) -> str:
    """A PV's name without its split piece's suffix (``l-block/2`` is ``l-block``)."""
    head, _, tail = name.rpartition("/")
    return building_name(head) if head and tail.isdigit() else name


def _draw_prism(ax, xy: np.ndarray, base: float, roof: float, alpha: float) -> None:
    """Walls and roof of a prism (footprint corners ``xy``, m)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    nxt = np.roll(xy, -1, axis=0)
    walls = [[(*a, base), (*b, base), (*b, roof), (*a, roof)] for a, b in zip(xy, nxt,
                                                                             strict=True)]
    top = [[(*p, roof) for p in xy]]
    ax.add_collection3d(Poly3DCollection(walls + top, facecolor="tab:red", alpha=alpha,
                                         edgecolor="darkred", linewidth=0.2))


def _draw_faces(ax, triangles: np.ndarray, edges: np.ndarray, alpha: float) -> None:
    """A polytope's faces (triangles, m) and its edges (segments, m)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    ax.add_collection3d(Poly3DCollection(list(triangles), facecolor="tab:red", alpha=alpha,
                                         linewidth=0))
    ax.add_collection3d(Line3DCollection(list(edges), colors="darkred", linewidths=0.6))


def _set_box(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    """Limits, and one metre as long on every axis (a dome is round, a flight flat)."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    span = np.maximum(hi - lo, 1e-9)
    ax.set_box_aspect(tuple(span))
    from matplotlib.ticker import MaxNLocator

    # ticks in proportion to each axis's drawn length: a flat box keeps its z labels apart
    for axis, n in zip((ax.xaxis, ax.yaxis, ax.zaxis), 8.0 * span / span.max(), strict=True):
        axis.set_major_locator(MaxNLocator(nbins=max(1, round(float(n))), min_n_ticks=2))
    ax.set_xlabel("$x_c$ (m)", labelpad=12)
    ax.set_ylabel("$y_c$ (m)", labelpad=10)
    ax.set_zlabel("altitude (m)")


def _clear_axis_labels(fig, ax, passes: int = 5, step_pt: float = 6.0) -> None:
    """Push the 3-D view's x and y labels off their tick labels.

    mplot3d puts an axis label at the middle of its edge, a ``labelpad`` out, and the tick
    labels where the view puts them: a tick near the middle can sit under the label. The
    view alone is drawn to place them (0.06-0.17 s; laying out the whole figure took
    0.63 s), and a label that overlaps a tick label moves out by ``step_pt`` points, up to
    ``passes`` times.
    """
    renderer = fig.canvas.get_renderer()
    for _ in range(passes):
        ax.draw(renderer)
        moved = False
        for axis in (ax.xaxis, ax.yaxis):
            label = axis.label.get_window_extent(renderer)
            if any(label.overlaps(tick.label1.get_window_extent(renderer))
                   for tick in axis.get_major_ticks()
                   if tick.label1.get_visible() and tick.label1.get_text()):
                axis.labelpad += step_pt
                moved = True
        if not moved:
            return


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
    _draw_pvs(ax3, pvs, radii, lo, hi, 0.0, float(t[-1]), closest)
    ax3.plot(*xr[:, :3].T, color="0.55", lw=1.5, label="reference (input held)")
    ax3.plot(*x[:, :3].T, color="tab:blue", lw=2, marker=".", ms=3, label="avoidance plan")
    ax3.plot(*ray.T, color="tab:blue", ls="--", lw=1.2, label="terminal ray")
    _set_box(ax3, lo, hi)
    ax3.legend(loc="upper left", fontsize=8)
    draw_views(plan, profile, pvs, radii, lo, hi, dense, dense_times(t), closest)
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
    _clear_axis_labels(fig, ax3)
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
    _draw_pvs(ax3, pvs, radii, lo, hi, trig or 0.0, float(t[-1]), closest)
    for n, p in enumerate(plans):
        ax3.plot(*p.T, color="tab:orange", lw=1, ls="--", label="plans" if n == 0 else None)
    pilot = np.where(override, np.nan, 1.0)[:, None] * x[:, :3]
    over = np.where(override, 1.0, np.nan)[:, None] * x[:, :3]
    ax3.plot(*pilot.T, color="0.4", lw=1.8, label="pilot")
    ax3.plot(*over.T, color="tab:blue", lw=2.2, label="override")
    k = None if trig is None else min(int(np.searchsorted(t, trig)), len(t) - 1)
    if k is not None:
        ax3.scatter(*x[k, :3], color="k", s=30, label=f"trigger {trig:.1f} s")
    _set_box(ax3, lo, hi)
    ax3.legend(loc="upper left", fontsize=8)
    draw_views(plan, profile, pvs, radii, lo, hi, x[:, :3], t, closest)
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
    _clear_axis_labels(fig, ax3)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_record(record: dict[str, Any], path: str | Path | None = None):
    """``plot_result`` or ``plot_episode``, whichever the record is."""
    if record.get("kind") == "episode":
        return plot_episode(record, path)
    return plot_result(record, path)
