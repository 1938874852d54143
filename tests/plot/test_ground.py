"""Terrain in the figures: drawn from the scenario's raster, the section under the path."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidopt.cli import app
from avoidopt.plot.figures import plot_result
from avoidopt.plot.ground import grid_of, heights_under
from tests.scenario.test_terrain import write_raster

RAMP = """
name: ramp
initial_state: {xc_m: -600.0, yc_m: 0.0, zc_m: 300.0, gamma_deg: 0.0, chi_deg: 0.0, V_mps: 130.0}
bounds: {z_min_m: 50.0, terminal_z_min_m: 50.0}
terrain: {file: ramp.tif, reach_m: 3000.0, outside: {height_m: 300.0}}
"""


def test_heights_under_a_ramp_are_the_ramp(tmp_path):
    x = -1000.0 + 50.0 * (np.arange(41) + 0.5)
    write_raster(tmp_path / "r.tif", np.tile(0.1 * x + 200.0, (41, 1)))
    from avoidopt.scenario.terrain import TerrainImport, read_grid

    g = read_grid(TerrainImport(file="r.tif"), tmp_path)
    pts = np.array([[-300.0, 10.0], [0.0, -200.0], [412.5, 300.0]])
    assert heights_under(g.xy_m, g.h_m, pts) == pytest.approx(0.1 * pts[:, 0] + 200.0)


def test_a_terrain_record_draws_its_ground_not_its_cells(tmp_path):
    x = -4000.0 + 100.0 * (np.arange(80) + 0.5)
    write_raster(tmp_path / "ramp.tif", np.tile(np.clip(0.05 * x + 200.0, 0.0, 280.0),
                                                (60, 1)), cell_m=100.0, west=-4000.0,
                 north=3000.0)
    (tmp_path / "ramp.yaml").write_text(RAMP)
    res = CliRunner().invoke(app, ["solve", str(tmp_path / "ramp.yaml"), "-o",
                                   str(tmp_path / "out"), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads((tmp_path / "out" / "result.json").read_text())
    assert any(pv["name"].startswith("terrain/") for pv in rec["prohibited_volumes"])
    assert grid_of(rec) is not None
    fig = plot_result(rec)
    ax3, plan, profile = fig.axes[0], fig.axes[1], fig.axes[2]
    assert [c.get_label() for c in profile.collections] == ["ground under the path"]
    assert plan.collections  # the filled contours
    assert "from its raster" in fig._suptitle.get_text()
    # no cell drawn as a red polytope in the 3-D view: only the ground's surface
    assert len(ax3.collections) == 1
    # the raster gone, the figure falls back on drawing the cells
    (tmp_path / "ramp.tif").unlink()
    assert grid_of(rec) is None
