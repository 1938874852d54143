"""The 3-D view of a figure: the PVs (near ones red, the rest grey), its box and labels.

Each axis is drawn at a whole stretch (:func:`stretch_3d`), stated on its label; a
building is cut at the box (mplot3d does not clip); labels are pushed off their tick
labels and off each other.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.plot.surfaces import polytope_faces, prism_outline, pv_surface
from avoidopt.plot.views import NEAR_M


def _atom_radius(H: np.ndarray, norm: str) -> float:
    """Radius (m) of ``||H d||_q <= 1``: ``rows^max(0, 1/2 - 1/q) / sigma_min(H)``, or inf."""
    smallest = float(np.linalg.svd(H, compute_uv=False).min())
    if smallest <= 0:
        return float("inf")
    return H.shape[0] ** max(0.0, 0.5 - 1.0 / float(norm)) / smallest


def column_half_width(pv: dict[str, Any]) -> np.ndarray | None:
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


def draw_pvs(ax, pvs: list[dict[str, Any]], radii: dict[str, float], lo: np.ndarray,
              hi: np.ndarray,
              t_s: float = 0.0, t_end_s: float | None = None,
              t_closest: dict[str, float] | None = None, near: set[str] | None = None) -> None:
    """PV surfaces at ``t_s``; a moving PV also at its closest approach, with its track.

    The PVs in ``near`` (:func:`~avoidopt.plot.views.near_names`) in red, the others
    grey; a building is cut at the view's box (mplot3d does not clip).
    """
    named: set[str] = set()
    for pv in pvs:
        tone = "tab:red" if near is None or pv["name"] in near else "0.6"
        c = np.asarray(pv["center"], float)
        v = np.asarray(pv.get("velocity", [0, 0, 0]), float)
        r = radii[pv["name"]]
        column = None if np.isfinite(r) else column_half_width(pv)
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
        alpha = 0.12 if moving or tone != "tab:red" else 0.25
        if outline is not None:  # a building: its footprint extruded, as it is
            _draw_prism(ax, *outline, lo, hi, alpha=alpha, tone=tone)
        elif faces is not None:  # a polytope: its flat faces and edges
            _draw_faces(ax, *faces, alpha=alpha, tone=tone)
        else:
            X, Y, Z = pv_surface(pv, lo, hi, t_s)
            ax.plot_surface(X, Y, Z, color=tone, alpha=alpha, linewidth=0, shade=True)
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


def legend(ax, pvs: list[dict[str, Any]], near: set[str]) -> None:
    """The 3-D view's legend, with the PVs' two tones when both are drawn."""
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    if len(near) < len(pvs):
        handles += [Patch(color="tab:red", alpha=0.4, label=f"PVs within {NEAR_M:.0f} m"),
                    Patch(color="0.6", alpha=0.4, label="other PVs")]
    ax.legend(handles=handles, loc="upper left", fontsize=8)


def building_name(name: str) -> str:
    """A PV's name without its split piece's suffix (``l-block/2`` is ``l-block``)."""
    head, _, tail = name.rpartition("/")
    return building_name(head) if head and tail.isdigit() else name


def _draw_prism(ax, xy: np.ndarray, base: float, roof: float, lo: np.ndarray, hi: np.ndarray,
                alpha: float, tone: str = "tab:red") -> None:
    """Walls and roof of a prism (footprint corners ``xy``, m), cut at the box ``lo``-``hi``."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from shapely import Polygon, box

    base, roof = max(base, float(lo[2])), min(roof, float(hi[2]))
    cut = Polygon(xy).intersection(box(lo[0], lo[1], hi[0], hi[1]))
    if roof <= base or cut.is_empty or cut.geom_type != "Polygon":
        return
    xy = np.asarray(cut.exterior.coords)[:-1]
    nxt = np.roll(xy, -1, axis=0)
    walls = [[(*a, base), (*b, base), (*b, roof), (*a, roof)] for a, b in zip(xy, nxt,
                                                                             strict=True)]
    top = [[(*p, roof) for p in xy]]
    edge = "darkred" if tone == "tab:red" else "0.45"
    ax.add_collection3d(Poly3DCollection(walls + top, facecolor=tone, alpha=alpha,
                                         edgecolor=edge, linewidth=0.2))


def _draw_faces(ax, triangles: np.ndarray, edges: np.ndarray, alpha: float,
                tone: str = "tab:red") -> None:
    """A polytope's faces (triangles, m) and its edges (segments, m)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    ax.add_collection3d(Poly3DCollection(list(triangles), facecolor=tone, alpha=alpha,
                                         linewidth=0))
    ax.add_collection3d(Line3DCollection(list(edges), colors="darkred" if tone == "tab:red"
                                         else "0.45", linewidths=0.6))


MIN_DRAWN_SHARE = np.array([0.35, 0.35, 0.25])
"""Shortest drawn length of the 3-D view's x, y and altitude axes, as a share of its
longest: a flight's box is kilometres long and a few hundred metres tall, which at one
scale is a thin strip in an empty panel. A shorter axis is stretched by a whole factor,
stated on its label (as the plan and the profile state theirs)."""


def stretch_3d(span: np.ndarray) -> np.ndarray:
    """Whole stretch factors (>= 1) of the 3-D view's axes for spans ``span`` (m)."""
    span = np.maximum(np.asarray(span, float), 1e-9)
    return np.maximum(1.0, np.ceil(MIN_DRAWN_SHARE * span.max() / span - 1e-9))


def set_box(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    """Limits, and each axis drawn at its stretch (:func:`stretch_3d`), stated on it."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    span = np.maximum(hi - lo, 1e-9)
    k = stretch_3d(span)
    drawn = span * k
    ax.set_box_aspect(tuple(drawn))
    from matplotlib.ticker import MaxNLocator

    # ticks in proportion to each axis's drawn length: a flat box keeps its z labels apart
    for axis, n in zip((ax.xaxis, ax.yaxis, ax.zaxis), 8.0 * drawn / drawn.max(), strict=True):
        axis.set_major_locator(MaxNLocator(nbins=max(1, round(float(n))), min_n_ticks=2))
    said = [f" x{f:.0f}" if f > 1 else "" for f in k]
    ax.set_xlabel(f"$x_c$ (m){said[0]}", labelpad=12)
    ax.set_ylabel(f"$y_c$ (m){said[1]}", labelpad=10)
    ax.set_zlabel(f"altitude (m){said[2]}")


def clear_axis_labels(fig, ax, passes: int = 5, step_pt: float = 6.0) -> None:
    """Push the 3-D view's axis labels off their tick labels.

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
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            label = axis.label.get_window_extent(renderer)
            if any(label.overlaps(tick.label1.get_window_extent(renderer))
                   for tick in axis.get_major_ticks()
                   if tick.label1.get_visible() and tick.label1.get_text()):
                axis.labelpad += step_pt
                moved = True
        if not moved:
            return




def spread_labels(fig, ax, step_pt: float = 4.0, pad_pt: float = 3.0, tries: int = 24
                  ) -> None:
    """Lift the 3-D view's PV labels off each other.

    Each label's box is its size at the point its 3-D position projects to (a label's own
    extent is measured at its unprojected coordinates), widened by ``pad_pt`` points (the
    final layout may draw the view a little smaller); from the lowest up, a label that
    overlaps one already placed is raised by ``step_pt`` points until it is clear (up to
    ``tries`` times). "tower-a" and "tower-b" of city-block were one blot.
    """
    from matplotlib.transforms import Bbox, ScaledTranslation
    from mpl_toolkits.mplot3d import proj3d

    texts = [t for t in ax.texts if t.get_visible() and t.get_text()]
    if len(texts) < 2:
        return
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    pad = pad_pt * fig.dpi / 72.0
    boxes = []
    for t in texts:
        x, y, z = t._x, t._y, t._z  # noqa: SLF001 -- Text3D keeps its 3-D position there
        px, py, _ = proj3d.proj_transform(x, y, z, ax.get_proj())
        ox, oy = ax.transData.transform((px, py))
        ext = t.get_window_extent(renderer)
        boxes.append(Bbox.from_bounds(ox, oy, ext.width, ext.height).padded(pad))
    step = step_pt * fig.dpi / 72.0
    placed: list = []
    for k in sorted(range(len(texts)), key=lambda k: boxes[k].y0):
        lift = 0.0
        for _ in range(tries):
            if not any(boxes[k].translated(0.0, lift).overlaps(p) for p in placed):
                break
            lift += step
        placed.append(boxes[k].translated(0.0, lift))
        if lift:
            texts[k].set_transform(texts[k].get_transform()
                                   + ScaledTranslation(0.0, lift / fig.dpi, fig.dpi_scale_trans))
