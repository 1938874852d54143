"""Terrain from a raster: cells as PVs, exact on planes, conservative by the twist, errors."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from affine import Affine

from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario
from avoidopt.scenario.terrain import cell, hull_tile, twist_m
from avoidopt.shapes import support
from tests.conftest import ROOT

CELL_M = 50.0


def write_raster(path, heights, cell_m=CELL_M, west=-1000.0, north=1000.0, nodata=None):
    """A local-metres GeoTIFF: row 0 north, column 0 west (cell centres half a cell in)."""
    h = np.asarray(heights, dtype="float32")
    with rasterio.open(path, "w", driver="GTiff", height=h.shape[0], width=h.shape[1],
                       count=1, dtype="float32",
                       transform=Affine(cell_m, 0.0, west, 0.0, -cell_m, north),
                       nodata=nodata) as dst:
        dst.write(h, 1)
    return path


def scenario_text(raster, z=300.0, extra=""):
    return f"""
name: t
initial_state: {{xc_m: 0.0, yc_m: 0.0, zc_m: {z}, gamma_deg: 0.0, chi_deg: 0.0, V_mps: 130.0}}
bounds: {{z_min_m: 50.0}}
terrain:
  file: {raster}
  reach_m: 400.0
{extra}"""


def _distance_above(pv, p):
    """Distance from a point above the cell's top to it: max over the H rows, exact for a
    point over a face (the nearest point is on that face)."""
    H = pv.atoms[0].H
    return float(np.max((H @ (p - pv.center) - 1.0) / np.linalg.norm(H, axis=1)))


def test_a_planar_ramp_cell_is_the_ramp_exactly():
    """Heights 0.2 x: the cell's top plane is the ramp, the distance from a point over its
    middle the closed-form distance to the plane z = 0.2 x."""
    xy = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    h = 0.2 * xy[:, 0] + 100.0
    pv = cell(xy, h, base_m=-200.0).canonical("c")
    assert len(pv.atoms[0].H) == 6  # 4 sides, one top plane, the base
    p = np.array([25.0, 25.0, 160.0])
    want = (160.0 - (0.2 * 25.0 + 100.0)) / np.sqrt(1.0 + 0.2**2)
    assert _distance_above(pv, p) == pytest.approx(want, abs=1e-9)
    assert support(pv, np.array([0.0, 0.0, 1.0])) + pv.center[2] == pytest.approx(110.0)


def test_a_twisted_cell_stands_above_its_patch_by_the_quarter_twist():
    xy = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    h = np.array([0.0, 40.0, 0.0, 40.0])  # a saddle: the patch is 20 m at the centre
    pv = cell(xy, h, base_m=-100.0).canonical("c")
    top = support(pv, np.array([0.0, 0.0, 1.0])) + pv.center[2]
    assert top == pytest.approx(40.0)
    # the hull over the centre stands at 40 (the high diagonal), the patch at 20
    H, c = pv.atoms[0].H, pv.center
    z = np.linspace(0.0, 60.0, 6001)
    inside = [np.all(H @ (np.array([25.0, 25.0, zz]) - c) <= 1.0 + 1e-12) for zz in z]
    assert z[np.flatnonzero(inside)].max() == pytest.approx(40.0, abs=0.011)
    grid = np.array([[0.0, 40.0], [40.0, 0.0]])
    assert twist_m(grid)[0, 0] == pytest.approx(20.0)  # 40 - 20: the conservatism stated


def test_cells_load_near_the_start_and_above_the_floor(tmp_path):
    h = np.zeros((41, 41))
    h[20, 22] = 200.0  # one peak 100 m east of the start
    raster = write_raster(tmp_path / "peak.tif", h)
    sc = load_scenario_text(tmp_path, scenario_text(raster.name))
    names = {pv.name for pv in sc._pvs}
    # the floor (50 m) is above every flat cell's top plus the clearance: only the four
    # cells round the peak can bind, and the tiles beyond the reach (all flat, dropped)
    assert names == {"terrain/19-21", "terrain/19-22", "terrain/20-21", "terrain/20-22"}
    peak = next(pv for pv in sc._pvs if pv.name == "terrain/19-21")
    top = support(peak, np.array([0.0, 0.0, 1.0])) + peak.center[2]
    assert top == pytest.approx(200.0)


def load_scenario_text(folder, text):
    path = folder / "t.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_a_reach_beyond_the_raster_is_an_error_unless_outside_says(tmp_path):
    raster = write_raster(tmp_path / "small.tif", np.full((9, 9), 100.0), west=-200.0,
                          north=200.0)
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(tmp_path, scenario_text(raster.name))
    assert "terrain.file" in str(err.value) and "outside.height_m" in str(err.value)
    sc = load_scenario_text(tmp_path, scenario_text(raster.name, extra="  outside: "
                                                    "{height_m: 120.0}\n"))
    strips = sorted(pv.name for pv in sc._pvs if "outside" in pv.name)
    assert strips == [f"terrain/outside-{s}" for s in ("east", "north", "south", "west")]


def test_missing_file_and_no_data_are_one_line_errors(tmp_path):
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(tmp_path, scenario_text("nowhere.tif"))
    assert "terrain.file" in str(err.value) and "no such raster" in str(err.value)
    h = np.full((41, 41), 100.0)
    h[20, 20] = -9999.0
    raster = write_raster(tmp_path / "hole.tif", h, nodata=-9999.0)
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(tmp_path, scenario_text(raster.name))
    assert "no data at raster cell" in str(err.value)


def test_the_shipped_dem_reads_as_the_usgs_grid():
    """jacksboro.tif: 344 x 403 cells of 3 arc-seconds, 236-1,076 m (matplotlib's sample)."""
    with rasterio.open(ROOT / "scenarios" / "jacksboro.tif") as src:
        z = src.read(1)
        assert z.shape == (344, 403) and (int(z.min()), int(z.max())) == (236, 1076)
        assert src.crs.to_epsg() == 4326
        assert src.transform.a == pytest.approx(3.0 / 3600.0)


def test_a_tile_holds_every_bilinear_patch_under_it():
    """A rough 5 x 5 tile: every point of its cells' bilinear patches, and the ground under
    them down to the base, is inside the tile's hull; its highest point is the highest
    centre."""
    rng = np.random.default_rng(7)
    n = 5
    x, y = np.meshgrid(np.arange(n) * 75.0, np.arange(n) * 92.0)
    h = 300.0 + 200.0 * rng.random((n, n))
    tile = hull_tile(np.column_stack([x.ravel(), y.ravel()]), h.ravel(), base_m=100.0)
    pv = tile.canonical("t")
    H, c = pv.atoms[0].H, pv.center
    s, t = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 7))
    for r in range(n - 1):
        for k in range(n - 1):
            z = ((1 - s) * (1 - t) * h[r, k] + s * (1 - t) * h[r, k + 1]
                 + s * t * h[r + 1, k + 1] + (1 - s) * t * h[r + 1, k])
            pts = np.column_stack([(k + s.ravel()) * 75.0, (r + t.ravel()) * 92.0, z.ravel()])
            for depth in (0.0, 150.0):
                gauge = (H @ (pts - [0.0, 0.0, depth] - c).T).max(axis=0)
                assert np.all(gauge <= 1.0 + 1e-9)
    top = support(pv, np.array([0.0, 0.0, 1.0])) + c[2]
    assert top == pytest.approx(h.max())


def test_no_data_beyond_the_reach_leaves_it_out_of_the_tiles(tmp_path):
    """A real DEM's no-data border, far from the start: the tiles there hull the centres
    that have data (Qhull took the NaNs before, and the load crashed)."""
    h = np.full((80, 80), 100.0)
    h[:5, :] = -9999.0
    write_raster(tmp_path / "edge.tif", h, west=-2000.0, north=2000.0, nodata=-9999.0)
    sc = load_scenario_text(tmp_path, scenario_text("edge.tif", z=100.0))
    tiles = [pv for pv in sc._pvs if "tile-0-" in pv.name]
    assert tiles  # the northern tiles, from their rows with data
    for pv in tiles:
        assert np.all(np.isfinite(pv.atoms[0].H))
        top = support(pv, np.array([0.0, 0.0, 1.0])) + pv.center[2]
        assert top == pytest.approx(100.0)
