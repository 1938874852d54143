"""The paper's Fig. 12 as it draws it: two plan views of one state of the approach.

Left, the two solves from that state: started from the reference (where Ipopt stopped)
and started from the shift chain (the plan, with its terminal ray). Right, what each
started from: the reference trajectory, and the chain's previous solution that was
shifted. PVs are drawn as their section at the aircraft's altitude (the zero level of
their gauge minus one), the clearance kept from them dotted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.plot.figures import RAY_SECONDS, pyplot

_GRID = 400
"""Points per side of the grid the PV sections are contoured on."""


def _ray_xy(x_N: np.ndarray) -> np.ndarray:
    """The terminal ray's horizontal trace: :data:`RAY_SECONDS` of flight from ``x_N``."""
    c, V, g = x_N[4], x_N[5], x_N[3]
    v = V * np.cos(g) * np.array([np.cos(c), np.sin(c)])
    return np.vstack([x_N[:2], x_N[:2] + RAY_SECONDS * v])


def _inside_near(pvs: Any, paths: np.ndarray, z_m: float, reach_m: float = 1500.0,
                 n: int = 120) -> np.ndarray:
    """Points (k, 2) inside a PV at ``z_m`` within ``reach_m`` (m) of the paths' box."""
    lo, hi = paths.min(axis=0) - reach_m, paths.max(axis=0) + reach_m
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    p = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z_m)], axis=-1)
    inside = np.zeros(gx.size, bool)
    for pv in pvs:
        inside |= pv.distance_lower_bound_m(p) <= 0.0
    return p[inside, :2].reshape(-1, 2)


def _sections(ax, pvs: Any, z_m: float, margin_m: float, lo: np.ndarray,
              hi: np.ndarray) -> None:
    """Each PV's section at altitude ``z_m`` (m), filled; the clearance line dotted."""
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], _GRID), np.linspace(lo[1], hi[1], _GRID))
    p = np.stack([gx, gy, np.full_like(gx, z_m)], axis=-1)
    for pv in pvs:
        d = pv.distance_lower_bound_m(p)
        if np.all(d > margin_m):
            continue
        ax.contourf(gx, gy, d, levels=[-np.inf, 0.0], colors=["0.55"], alpha=0.6)
        if margin_m > 0:
            ax.contour(gx, gy, d, levels=[margin_m], colors=["0.35"], linestyles=":",
                       linewidths=0.8)
        c = pv.center[:2]
        if lo[0] <= c[0] <= hi[0] and lo[1] <= c[1] <= hi[1]:
            ax.annotate(pv.name, c, ha="center", va="center", fontsize=8)


def plot_fig12(scene: Any, t0_s: float, solutions: dict[str, Any], link: Any,
               margin_m: float, path: str | Path | None = None):
    """Draw the paper's Fig. 12 of the state at ``t0_s`` (s); saved to ``path`` if given.

    ``solutions`` by guess (``reference``, ``shift``), ``link`` the chain's solution the
    shift started from, ``margin_m`` the clearance (m) the model keeps.
    """
    plt = pyplot()
    ref, shift = solutions["reference"], solutions["shift"]
    pts = [ref.x[:, :2], shift.x[:, :2], ref.x_ref[:, :2], _ray_xy(shift.x[-1])]
    if link is not None:
        pts.append(link.x[:, :2])
    pts.append(_inside_near(scene.pvs, np.vstack(pts), float(shift.x[0, 2])))
    allp = np.vstack(pts)
    pad = 0.12 * max(np.ptp(allp[:, 0]), np.ptp(allp[:, 1]), 500.0)
    lo, hi = allp.min(axis=0) - pad, allp.max(axis=0) + pad
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.4), layout="constrained", sharey=True)
    z = float(shift.x[0, 2])
    for ax in axes:
        _sections(ax, scene.pvs, z, margin_m, lo, hi)
        ax.plot(*shift.x[0, :2], "ko", ms=4)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("$x_c$ (m)")
    axes[0].set_ylabel("$y_c$ (m)")
    left, right = axes
    left.plot(ref.x[:, 0], ref.x[:, 1], "--", color="tab:red",
              label=f"from the reference: {ref.status}, {ref.iterations} iterations "
                    "(last iterate)")
    left.plot(shift.x[:, 0], shift.x[:, 1], "-", color="tab:blue", lw=2,
              label=f"from the shift chain: {shift.status}, {shift.iterations} iterations")
    left.plot(*_ray_xy(shift.x[-1]).T, ":", color="tab:blue", label="its terminal ray")
    left.set_title(f"The two solves from the state at t0 = {t0_s:.1f} s")
    right.plot(ref.x_ref[:, 0], ref.x_ref[:, 1], "-", color="tab:red",
               label="the reference (the pilot's input held)")
    if link is not None:
        dt = float(link.t_s[1] - link.t_s[0])  # a shift is by whole intervals
        right.plot(link.x[:, 0], link.x[:, 1], "-", color="tab:blue",
                   label=f"the chain's solution from t0 = {link.t0_s:.1f} s, shifted "
                         f"{round((t0_s - link.t0_s) / dt) * dt:.1f} s")
        right.plot(*link.x[0, :2], "o", color="tab:blue", ms=4)
    right.set_title("What each solve started from")
    for ax in axes:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, frameon=False)
    fig.suptitle(f"Fig. 12: at the same state, reference initialisation against the "
                 f"shift chain (PVs at the aircraft's altitude, {z:.0f} m; clearance "
                 f"{margin_m:.1f} m dotted)", fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
