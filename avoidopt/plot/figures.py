"""Paper-style figures (Figs. 7-12) of result and episode records, with matplotlib.

A 3-D view of the PVs, the reference, the avoidance trajectory and its dashed terminal
ray; beside it the state panels (x_c, y_c, z_c, gamma, chi, V) and the input panels
(alpha, mu, throttle) over time with their bounds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.plot.surfaces import prism_outline, pv_surface

RAY_SECONDS = 15.0
"""Length of the drawn terminal ray, in seconds of flight."""

_STATE_PANELS = [("xc", "x_c (m)", 1.0), ("yc", "y_c (m)", 1.0), ("zc", "z_c (m)", 1.0),
                 ("gamma", "gamma (deg)", 180 / np.pi), ("chi", "chi (deg)", 180 / np.pi),
                 ("V", "V (m/s)", 1.0)]
_INPUT_PANELS = [("alpha", "alpha (deg)", 180 / np.pi), ("mu", "mu (deg)", 180 / np.pi),
                 ("throttle", "throttle", 1.0)]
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
    fig = plt.figure(figsize=(17, 8), layout="constrained")
    # room for the 3-D view's z label before the first panel
    grid = fig.add_gridspec(3, 6, width_ratios=[1.2, 1.2, 0.25, 1, 1, 1])
    ax3 = fig.add_subplot(grid[:, :2], projection="3d")
    panels = [fig.add_subplot(grid[r, 3 + c]) for r in range(3) for c in range(3)]
    return fig, ax3, panels


def _box(points: np.ndarray, pvs: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """A drawing box around the paths and the (bounded parts of the) PVs near them."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = max(float(np.max(hi - lo)), 200.0)
    lo, hi = lo - 0.15 * span, hi + 0.15 * span
    lo[2], hi[2] = 0.0, max(hi[2], 1.3 * float(points[:, 2].max()))
    return lo, hi


def _draw_pvs(ax, pvs: list[dict[str, Any]], lo: np.ndarray, hi: np.ndarray,
              t_s: float = 0.0, t_end_s: float | None = None,
              t_closest: dict[str, float] | None = None) -> None:
    """PV surfaces at ``t_s``; a moving PV also at its closest approach, with its track."""
    for pv in pvs:
        c = np.asarray(pv["center"], float)
        v = np.asarray(pv.get("velocity", [0, 0, 0]), float)
        if np.any(c < lo - 2 * (hi - lo)) or np.any(c > hi + 2 * (hi - lo)):
            continue  # far outside the view
        moving = bool(np.any(v)) and t_end_s is not None
        outline = prism_outline(pv, t_s)
        if outline is not None:  # a building: its footprint extruded, as it is
            _draw_prism(ax, *outline, alpha=0.12 if moving else 0.25)
        else:
            X, Y, Z = pv_surface(pv, lo, hi, t_s)
            ax.plot_surface(X, Y, Z, color="tab:red", alpha=0.12 if moving else 0.25,
                            linewidth=0, shade=True)
        if len(pvs) <= 30:  # a city's names would hide it
            ax.text(*(c + t_s * v), pv["name"], fontsize=7, color="darkred")
        if moving:
            track = c + np.outer(np.linspace(t_s, t_end_s, 20), v)
            ax.plot(*track.T, color="darkred", lw=1, ls=":")
            tc = (t_closest or {}).get(pv["name"])
            if tc is not None:
                X, Y, Z = pv_surface(pv, lo, hi, tc)
                ax.plot_surface(X, Y, Z, color="tab:red", alpha=0.35, linewidth=0, shade=True)
                ax.text(*(c + tc * v), f"{pv['name']} at {tc:.1f} s", fontsize=7,
                        color="darkred")


def _draw_prism(ax, xy: np.ndarray, base: float, roof: float, alpha: float) -> None:
    """Walls and roof of a prism (footprint corners ``xy``, m)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    nxt = np.roll(xy, -1, axis=0)
    walls = [[(*a, base), (*b, base), (*b, roof), (*a, roof)] for a, b in zip(xy, nxt,
                                                                             strict=True)]
    top = [[(*p, roof) for p in xy]]
    ax.add_collection3d(Poly3DCollection(walls + top, facecolor="tab:red", alpha=alpha,
                                         edgecolor="darkred", linewidth=0.2))


def _set_box(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    # true proportions flatten a 20 s flight to a line: heights are drawn at least 0.4 high
    span = np.maximum(hi - lo, 1e-9) / np.max(hi - lo)
    ax.set_box_aspect((span[0], max(span[1], 0.4), max(span[2], 0.4)))
    ax.set_xlabel("x_c (m)")
    ax.set_ylabel("y_c (m)")
    ax.set_zlabel("z_c (m)")


def _ray(x_N: np.ndarray) -> np.ndarray:
    g, c, V = x_N[3], x_N[4], x_N[5]
    v = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    return np.vstack([x_N[:3], x_N[:3] + RAY_SECONDS * v])


def _bounds(ax, t: np.ndarray, lim: dict[str, Any] | None, values: np.ndarray, n: int,
            scale: float, kind: str) -> None:
    """Dotted bounds of component ``n``; an altitude ceiling far above the data is left out."""
    if lim is None:
        return
    lo = np.array([np.nan if r[n] is None else r[n] for r in lim[f"{kind}_lb"]], float)
    hi = np.array([np.nan if r[n] is None else r[n] for r in lim[f"{kind}_ub"]], float)
    m = min(len(t), len(lo))
    for b in (lo, hi):
        shown = b[:m][np.isfinite(b[:m])]
        far = kind == "x" and n == 2 and shown.size and shown.min() > 3 * float(np.max(values))
        if shown.size and not far:
            ax.plot(t[:m], scale * b[:m], color="grey", ls=":", lw=1)


def plot_result(record: dict[str, Any], path: str | Path | None = None):
    """The figure of one solve (``result.json``); written to ``path`` when given."""
    fig, ax3, panels = _figure()
    tr, ref = record["trajectory"], record["reference"]
    x = np.column_stack([tr[k] for k in _STATE_INDEX])
    xr = np.column_stack([ref[k] for k in _STATE_INDEX])
    t = np.asarray(tr["t"], float)
    ray = _ray(x[-1])
    lo, hi = _box(np.vstack([x[:, :3], xr[:, :3], ray]), record["prohibited_volumes"])
    closest = {pv["name"]: float(t[pv["min_gauge_node"]])
               for pv in record["prohibited_volumes"] if "min_gauge_node" in pv}
    _draw_pvs(ax3, record["prohibited_volumes"], lo, hi, 0.0, float(t[-1]), closest)
    ax3.plot(*xr[:, :3].T, color="0.55", lw=1.5, label="reference")
    ax3.plot(*x[:, :3].T, color="tab:blue", lw=2, marker=".", ms=3, label="avoidance")
    ax3.plot(*ray.T, color="tab:blue", ls="--", lw=1.2, label="terminal ray")
    _set_box(ax3, lo, hi)
    ax3.legend(loc="upper left", fontsize=8)
    lim = record.get("limits")
    for ax, (key, label, scale) in zip(panels[:6], _STATE_PANELS, strict=True):
        ax.plot(t, scale * np.asarray(ref[key]), color="0.55", lw=1)
        ax.plot(t, scale * np.asarray(tr[key]), color="tab:blue")
        _bounds(ax, t, lim, np.asarray(tr[key]), _STATE_INDEX[key], scale, "x")
        ax.set_ylabel(label)
    for ax, (key, label, scale) in zip(panels[6:], _INPUT_PANELS, strict=True):
        ax.step(t, scale * np.asarray(tr[key]), where="post", color="tab:blue")
        _bounds(ax, t, lim, np.asarray(tr[key]), _INPUT_INDEX[key], scale, "u")
        ax.set_ylabel(label)
        ax.set_xlabel("t (s)")
    g = min((pv["min_gauge"] for pv in record["prohibited_volumes"]), default=float("nan"))
    fig.suptitle(f"{record['scenario']['name']}: {record['status']}, {record['iterations']} "
                 f"iterations, {record['timings']['solve_s']:.3f} s; smallest gauge {g:.4f}")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_episode(record: dict[str, Any], path: str | Path | None = None):
    """The figure of a receding-horizon episode (``episode.json``)."""
    fig, ax3, panels = _figure()
    f = record["flown"]
    t = np.asarray(f["t"], float)
    x = np.column_stack([f[k] for k in _STATE_INDEX])
    override = np.asarray(f["mode"]) == "override"
    plans = [np.column_stack([p["nodes"][k] for k in ("xc", "yc", "zc")])
             for p in record.get("plans", [])]
    lo, hi = _box(np.vstack([x[:, :3], *plans]) if plans else x[:, :3],
                  record["prohibited_volumes"])
    trig = record.get("trigger_time_s")
    _draw_pvs(ax3, record["prohibited_volumes"], lo, hi, trig or 0.0)
    for p in plans:
        ax3.plot(*p.T, color="tab:orange", lw=1, ls="--")
    pilot = np.where(override, np.nan, 1.0)[:, None] * x[:, :3]
    over = np.where(override, 1.0, np.nan)[:, None] * x[:, :3]
    ax3.plot(*pilot.T, color="0.4", lw=1.8, label="pilot")
    ax3.plot(*over.T, color="tab:blue", lw=2.2, label="override")
    if trig is not None:
        k = int(np.searchsorted(t, trig))
        ax3.scatter(*x[min(k, len(t) - 1), :3], color="k", s=30, label=f"trigger {trig:.1f} s")
    _set_box(ax3, lo, hi)
    ax3.legend(loc="upper left", fontsize=8)
    for ax, (key, label, scale) in zip(panels[:6], _STATE_PANELS, strict=True):
        ax.plot(t, scale * np.asarray(f[key]), color="tab:blue")
        ax.set_ylabel(label)
    for ax, (key, label, scale) in zip(panels[6:], _INPUT_PANELS, strict=True):
        ax.plot(t, scale * np.asarray(f[key]), color="tab:blue")
        ax.set_ylabel(label)
        ax.set_xlabel("t (s)")
    for ax in panels:
        if trig is not None:
            ax.axvline(trig, color="k", lw=0.8, ls="--")
    mg = record.get("min_gauge") or {}
    fig.suptitle(f"{record['scenario']['name']} episode: trigger "
                 f"{'none' if trig is None else f'{trig:.1f} s'}, {record['solves']['count']} "
                 f"solves; smallest flown gauge {mg.get('min_gauge', float('nan')):.4f} "
                 f"({mg.get('pv', '-')})")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_record(record: dict[str, Any], path: str | Path | None = None):
    """``plot_result`` or ``plot_episode``, whichever the record is."""
    if record.get("kind") == "episode":
        return plot_episode(record, path)
    return plot_result(record, path)
