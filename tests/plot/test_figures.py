"""Figures are drawn from records alone, for results and episodes."""

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidopt.cli import app
from avoidopt.plot import pv_surface
from avoidopt.records import write_json

runner = CliRunner()


def test_pv_surface_lies_on_the_boundary(solved):
    _, _, rec = solved("urban")
    lo, hi = np.array([-5e3, -5e3, 0.0]), np.array([5e3, 5e3, 2e3])
    from avoidopt.verify import pv_gauge

    for pv in rec["prohibited_volumes"]:
        X, Y, Z = pv_surface(pv, lo, hi)
        pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        g = pv_gauge(pv, pts)
        inside_box = np.all((pts > lo + 1e-6) & (pts < hi - 1e-6), axis=1)
        # points not cut by the box are on the boundary: gauge 1
        assert np.allclose(g[inside_box], 1.0, atol=1e-6), pv["name"]
        assert np.all(g <= 1.0 + 1e-6)


def test_the_3d_view_states_its_stretch_and_is_fitted_to_the_flight(solved):
    """Each 3-D axis drawn at the whole stretch its label states (a flight's box is a thin
    strip at one scale: issue 47, item 2), none drawn under a quarter of the longest; the
    view holds the path and the dome, from the ground to a little above the highest node
    (not 900 m for a path below 300 m); the plan and profile say their stretch; Greek
    symbols in the panels; the clearance in metres in the title."""
    import re

    from avoidopt.plot import plot_result

    _, sol, rec = solved("hemisphere")
    fig = plot_result(rec)
    ax3, plan, profile = fig.axes[:3]
    spans = np.array([np.diff(ax3.get_xlim())[0], np.diff(ax3.get_ylim())[0],
                      np.diff(ax3.get_zlim())[0]])
    said = []
    for label in (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()):
        found = re.search(r" x(\d+)$", label)
        said.append(float(found.group(1)) if found else 1.0)
    aspect = np.asarray(ax3.get_box_aspect(), float)
    assert np.allclose(aspect / aspect.max(), spans * said / (spans * said).max(), rtol=1e-6)
    assert said[0] == 1.0 and max(said) > 1.0  # the hemisphere's box is long and low
    assert (aspect / aspect.max()).min() >= 0.25 - 1e-9
    top = float(sol.x[:, 2].max())
    assert ax3.get_zlim()[0] == 0.0 and top < ax3.get_zlim()[1] < 1.5 * top
    assert ax3.get_xlim()[0] <= 1250.0 and ax3.get_xlim()[1] >= 1750.0  # the dome's extent
    assert plan.get_title() == "plan view"
    for view in (plan, profile):  # each view says its stretch, and it is that stretch
        fig.draw_without_rendering()
        box = view.get_window_extent()
        stretch = ((np.diff(view.get_xlim())[0] / box.width)
                   / (np.diff(view.get_ylim())[0] / box.height))
        label = view.get_ylabel()
        assert ("scale x" in label) == (stretch > 1.5), (label, stretch)
        if stretch > 1.5:
            assert abs(float(label.rsplit("x", 1)[1]) - stretch) <= 0.5 + 0.05 * stretch
    assert profile.collections  # the dome's section under the track
    assert "gamma" in fig.axes[6].get_ylabel() and "$" in fig.axes[6].get_ylabel()
    assert "clearance 25.1 m (asked 23.8 m)" in fig._suptitle.get_text()


def _touching_tick_labels(fig, ax) -> list[str]:
    """The 3-D view's axes whose label overlaps one of its tick labels, as laid out."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    return [name for name, axis in (("x", ax.xaxis), ("y", ax.yaxis), ("z", ax.zaxis))
            if any(axis.label.get_window_extent(renderer).overlaps(
                tick.label1.get_window_extent(renderer)) for tick in axis.get_major_ticks()
                if tick.label1.get_visible() and tick.label1.get_text())]


@pytest.mark.parametrize("name", ["hemisphere", "urban"])
def test_the_3d_axis_labels_clear_their_tick_labels(solved, tmp_path, name):
    """The x label sat on the middle tick label of both views (it is placed at the edge's
    middle); the figure as written has every 3-D axis label clear of its ticks."""
    from avoidopt.plot import plot_result

    _, _, rec = solved(name)
    fig = plot_result(rec, tmp_path / "figure.png")
    assert _touching_tick_labels(fig, fig.axes[0]) == []


def _label_boxes(fig, ax) -> list:
    """Display boxes of the 3-D view's text labels, each at its projected 3-D point."""
    from matplotlib.transforms import Affine2D
    from mpl_toolkits.mplot3d import proj3d

    fig.canvas.draw()  # as written: every transform in place
    renderer = fig.canvas.get_renderer()
    boxes = []
    for t in ax.texts:
        px, py, _ = proj3d.proj_transform(t._x, t._y, t._z, ax.get_proj())
        at = t.get_transform().transform((px, py))  # as Text3D draws it, any lift included
        ext = t.get_window_extent(renderer)
        moved = Affine2D().translate(*(at - np.array([ext.x0, ext.y0])))
        boxes.append((t.get_text(), ext.transformed(moved)))
    return boxes


@pytest.mark.parametrize("name", ["urban", "city-block"])
def test_no_two_labels_overlap_and_each_stays_in_its_panel(solved, name):
    """Issue 47, items 3 and 4: "tower-a" and "tower-b" were one blot in city-block's 3-D
    view; a closest point's label ran off the plan view. Measured as drawn."""
    from avoidopt.plot import plot_result

    _, _, rec = solved(name)
    fig = plot_result(rec)
    assert _touching_tick_labels(fig, fig.axes[0]) == []  # axis labels off their ticks too
    boxes = _label_boxes(fig, fig.axes[0])
    assert len(boxes) >= 5
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            assert not box_a.overlaps(box_b), (a, b)
    renderer = fig.canvas.get_renderer()
    for view in fig.axes[1:3]:  # the plan and the profile: captions inside, apart
        frame = view.get_window_extent(renderer)
        texts = [t.get_window_extent(renderer) for t in view.texts]
        assert texts and all(frame.x0 - 1 <= t.x0 and t.x1 <= frame.x1 + 1 for t in texts)
        for i, a in enumerate(texts):
            assert not any(a.overlaps(b) for b in texts[i + 1:])


def test_plot_command_writes_a_figure(solved, tmp_path):
    _, _, rec = solved("hemisphere")
    write_json(tmp_path / "result.json", rec)
    res = runner.invoke(app, ["plot", str(tmp_path / "result.json")])
    assert res.exit_code == 0, res.output
    png = (tmp_path / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    # the folder holding the record will do, as a user types it after `solve -o`
    (tmp_path / "figure.png").unlink()
    res = runner.invoke(app, ["plot", str(tmp_path)])
    assert res.exit_code == 0 and (tmp_path / "figure.png").is_file(), res.output
    empty = tmp_path / "empty"
    empty.mkdir()
    res = runner.invoke(app, ["plot", str(empty)])
    assert res.exit_code == 2 and "no results.parquet, episode.json or result.json" in res.output
    assert "Traceback" not in res.output


def test_plot_an_episode(tmp_path):
    import avoidopt
    from avoidopt.plot import plot_episode
    from avoidopt.records.episode import build_episode_record
    from avoidopt.scenario import load_scenario, scenario_with

    sc = scenario_with(load_scenario("hemisphere"), {"simulation": {"duration_s": 4.0}})
    ep = build_episode_record(avoidopt.simulate(avoidopt.compile(sc)))
    fig = plot_episode(ep, tmp_path / "episode.png")
    assert (tmp_path / "episode.png").stat().st_size > 50_000
    # the 3-D view, the plan view, the vertical profile and nine panels
    assert len(fig.axes) == 12
    pilot, override = (line for line in fig.axes[3].lines if line.get_label() in
                       ("pilot", "override"))
    assert pilot.get_color() != override.get_color()


def test_moving_pv_surface_is_where_the_pv_is_then():
    from avoidopt.verify import pv_gauge

    pv = {"name": "m", "center": [0.0, 0.0, 500.0], "velocity": [-100.0, 0.0, 0.0],
          "atoms": [{"norm": "2", "H": (np.eye(3) / 50.0).tolist()}]}
    lo, hi = np.array([-5e3, -5e3, 0.0]), np.array([5e3, 5e3, 2e3])
    X, Y, Z = pv_surface(pv, lo, hi, t_s=10.0)
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    assert np.allclose(pv_gauge(pv, pts, 10.0), 1.0)
    assert np.allclose(pts.mean(axis=0)[0], -1000.0, atol=5.0)


def test_interactive_view(solved):
    from avoidopt.plot.interactive import view3d

    _, _, rec = solved("hemisphere")
    fig = view3d(rec)
    names = [tr.name for tr in fig.data]
    assert names == ["dome", "reference", "avoidance", "terminal ray"]
    assert fig.layout.scene.aspectmode == "data"


def test_a_moving_pv_is_drawn_when_it_comes_closest(solved):
    """Issue 47, items 1-2: the intruder was drawn where it is at t = 0, and the path seemed
    to fly through it in a safe plan; the views' stretch was unstated; bounds ramped."""
    from avoidopt.plot import plot_result

    _, sol, rec = solved("intruder")
    fig = plot_result(rec)
    ax3, plan, profile = fig.axes[0], fig.axes[1], fig.axes[2]
    where = rec["certificate"]["clearance"]["pvs"]["intruder"]["where"]
    t_c = float(where.split("t = ")[1].split(" s")[0])
    labels = [t.get_text() for t in plan.texts]
    (at,) = [s for s in labels if s.startswith("intruder at ")]
    assert abs(float(at.split()[2]) - t_c) <= 0.5  # drawn when closest, the time said
    assert any(s.startswith("closest 25.") and "(intruder)" in s for s in labels)
    assert any(s == at for s in (t.get_text() for t in ax3.texts))  # the 3-D view agrees
    assert "vertical scale x" in profile.get_ylabel()
    assert "lateral scale x" in plan.get_ylabel()
    gamma = fig.axes[6]  # the flight-path angle panel: its terminal bound is a step
    (upper,) = [ln for ln in gamma.lines if ln.get_linestyle() == ":" and
                np.nanmax(ln.get_ydata()) > 19.0]
    assert upper.get_drawstyle().startswith("steps")


def test_a_split_building_is_labelled_once(solved):
    """Issue 47, item 3: "l-block/1" and "l-block/2" were two labels on one building."""
    from avoidopt.plot import plot_result
    from avoidopt.plot.scene import building_name

    _, _, rec = solved("city-block")
    labels = [t.get_text() for t in plot_result(rec).axes[0].texts]
    pieces = [pv["name"] for pv in rec["prohibited_volumes"]]
    assert any(n != building_name(n) for n in pieces)  # the scene has split buildings
    assert len(labels) == len(set(labels)) and not any(building_name(s) != s for s in labels)
    assert set(labels) == {building_name(n) for n in pieces}
