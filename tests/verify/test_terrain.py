"""The terrain part of the certificate: the raw raster, distances known in closed form."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from avoidopt.cli import app
from avoidopt.scenario.terrain import TerrainImport
from avoidopt.verify import terrain
from avoidopt.verify.certificate import certify
from tests.scenario.test_terrain import CELL_M, write_raster

TOL_M = 0.01


def _spec(path, **kw):
    return TerrainImport(file=str(path), **kw)


def _check(spec, p, margin=23.8, v=(130.0, 0.0, 0.0)):
    p = np.asarray(p, float)
    return terrain.check(spec, None, p, np.zeros(len(p) - 1), np.asarray(v, float), margin,
                         TOL_M)


def test_a_plane_is_its_height_below_and_beyond_it_the_outside_decides(tmp_path):
    h = np.full((41, 41), 100.0)
    h[0, 40] = 300.0  # one peak in the far corner, away from the path
    spec = _spec(write_raster(tmp_path / "flat.tif", h))
    p = [[-300.0, 0.0, 150.0], [-250.0, 0.0, 150.0], [-200.0, 0.0, 150.0]]
    out = _check(spec, p)
    assert out["path_m"] == pytest.approx(50.0)
    # no outside given: beyond the edge the ground is taken at the raster's highest, 300 m,
    # and the level ray at 150 m meets it
    assert out["outside_assumed"] and out["ray_m"] == pytest.approx(-150.0)
    assert not out["passed"]
    out = _check(_spec(spec.file, outside={"height_m": 100.0}), p)
    assert out["passed"] and out["min_m"] == pytest.approx(50.0)
    climb = _check(spec, p, v=(120.0, 0.0, 20.0))  # climbs clear of every height
    assert climb["ray_m"] > 23.8 and climb["passed"]


def test_a_ramp_is_its_closed_form_distance(tmp_path):
    x = -1000.0 + CELL_M * (np.arange(41) + 0.5)
    spec = _spec(write_raster(tmp_path / "ramp.tif", np.tile(0.2 * x + 300.0, (41, 1))),
                 clearance_m=200.0)  # every cell near the path gets its conic program
    p = [[-300.0, 0.0, 300.0], [-250.0, 0.0, 300.0]]
    out = _check(spec, p, margin=200.0, v=(0.0, 0.0, 130.0))
    want = (300.0 - (0.2 * -250.0 + 300.0)) / np.sqrt(1.0 + 0.2**2)
    assert out["programs"] > 0
    assert out["path_m"] == pytest.approx(want, abs=1e-3)


def test_a_single_peak_is_its_height_below(tmp_path):
    h = np.zeros((41, 41))
    h[20, 20] = 200.0
    spec = _spec(write_raster(tmp_path / "peak.tif", h), clearance_m=100.0)
    peak = np.array([-1000.0 + 20.5 * CELL_M, 1000.0 - 20.5 * CELL_M])
    p = [[peak[0] - 40.0, peak[1], 260.0], [peak[0] + 40.0, peak[1], 260.0]]
    out = _check(spec, p, margin=100.0, v=(0.0, 0.0, 130.0))
    assert out["path_m"] == pytest.approx(60.0, abs=1e-3)
    assert not out["passed"]  # 60 m, 100 asked


def test_a_chord_10_m_under_a_ridge_between_nodes_above_it_fails(tmp_path):
    h = np.zeros((41, 41))
    h[:, 20] = 300.0  # a ridge one cell wide: a tent, 0 -> 300 -> 0 over 100 m
    spec = _spec(write_raster(tmp_path / "ridge.tif", h), outside={"height_m": 0.0})
    crest = -1000.0 + 20.5 * CELL_M
    p = [[crest - 40.0, 0.0, 290.0], [crest + 40.0, 0.0, 290.0]]  # nodes 230 m above
    assert 290.0 - 300.0 * (1.0 - 40.0 / CELL_M) > 200.0
    out = _check(spec, p, v=(0.0, 0.0, 130.0))
    assert not out["passed"]
    assert out["path_m"] == pytest.approx(0.0, abs=1e-6)  # it meets the ground


RIDGE_M = 250.0
VALLEY_CELL_M = 90.0
VALLEY = """
name: valley
description: Along a valley three cells wide between ridges 250 m high
initial_state: {{xc_m: 0.0, yc_m: {y0}, zc_m: 100.0, gamma_deg: 0.0, chi_deg: 0.0, V_mps: 130.0}}
bounds: {{z_min_m: 50.0, terminal_z_min_m: 50.0}}
terrain:
  file: valley.tif
  reach_m: 3200.0
  outside: {{height_m: 0.0}}
"""


@pytest.fixture(scope="module")
def valley(tmp_path_factory):
    """Rows 0-5 and 9-14 a ridge 250 m high, rows 6-8 the floor at 0: three cells of 90 m
    (the aircraft flies at 100 m)."""
    folder = tmp_path_factory.mktemp("valley")
    h = np.full((15, 110), RIDGE_M)
    h[6:9] = 0.0
    write_raster(folder / "valley.tif", h, cell_m=VALLEY_CELL_M, west=-3500.0,
                 north=7.5 * VALLEY_CELL_M)
    y0 = 0.0  # over the middle row of the floor
    (folder / "valley.yaml").write_text(VALLEY.format(y0=y0))
    from typer.testing import CliRunner

    res = CliRunner().invoke(app, ["solve", str(folder / "valley.yaml"), "-o",
                                   str(folder / "out"), "--json"])
    assert res.exit_code == 0, res.output
    return folder, json.loads((folder / "out" / "result.json").read_text()), y0


def test_a_valley_three_cells_wide_is_flown_through_not_over(valley):
    folder, rec, y0 = valley
    assert rec["status"] == "optimal"
    tr = rec["trajectory"]
    assert max(tr["zc"]) < RIDGE_M - 23.8  # below the ridges
    assert max(abs(y - y0) for y in tr["yc"]) < VALLEY_CELL_M  # over the floor
    cert = certify(rec, scenario=str(folder / "valley.yaml"))
    assert cert["terrain"]["passed"] and cert["passed"], cert["terrain"]


def test_a_doctored_record_through_the_ridge_is_rejected_with_the_scenario(valley):
    """Two neighbouring nodes, each above the ground (the valley floor and the flat beyond
    the ridge), whose chord goes through the ridge: the raster part fails."""
    folder, rec, y0 = valley
    bad = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    bad["trajectory"]["yc"][26] = y0 + 900.0  # beyond the north ridge, 100 m over flat 0
    cert = certify(bad, scenario=str(folder / "valley.yaml"))
    assert not cert["terrain"]["passed"] and not cert["passed"]
    assert cert["terrain"]["path_m"] <= 0.0  # its chord meets the ridge


# found by a review that tried to make the part pass unsafe paths (2026-12-25)

def test_a_descending_terminal_ray_fails_even_high_above_the_raster(tmp_path):
    spec = _spec(write_raster(tmp_path / "flat.tif", np.zeros((41, 41))),
                 outside={"height_m": 0.0})
    p = [[-300.0, 0.0, 2000.0], [-250.0, 0.0, 2000.0]]
    out = _check(spec, p, v=(128.0, 0.0, -22.6))  # -10 deg
    assert out["ray_m"] == -np.inf and not out["passed"]


def test_a_ray_from_beyond_the_edge_is_checked_over_the_raster_it_enters(tmp_path):
    h = np.zeros((41, 41))
    h[15:26, 15:26] = 1000.0  # a block in the middle
    spec = _spec(write_raster(tmp_path / "block.tif", h), outside={"height_m": 0.0})
    p = [[-1300.0, 0.0, 500.0], [-1200.0, 0.0, 500.0]]  # west of the raster, 500 m up
    out = _check(spec, p)  # level, east, through the block
    assert out["path_m"] == pytest.approx(500.0) and not out["passed"]
    assert out["ray_m"] < 1e-6


def test_a_path_near_the_edge_below_the_outside_ground_fails(tmp_path):
    """1 m inside the raster's edge, 300 m below the outside ground beyond it."""
    spec = _spec(write_raster(tmp_path / "low.tif", np.zeros((41, 41)), cell_m=10.0,
                              west=-200.0, north=200.0), outside={"height_m": 400.0})
    x = -200.0 + 40.5 * 10.0 - 1.0
    out = _check(spec, [[x, -50.0, 100.0], [x, 50.0, 100.0]], v=(0.0, 0.0, 130.0))
    assert out["path_m"] == pytest.approx(1.0) and not out["passed"]


def test_a_level_ray_is_followed_across_a_raster_wider_than_200_km(tmp_path):
    h = np.zeros((3, 1200))
    h[:, 1143] = 1000.0  # a ridge 228.7 km east
    spec = _spec(write_raster(tmp_path / "long.tif", h, cell_m=200.0, west=-100.0,
                              north=300.0), outside={"height_m": 0.0})
    p = [[0.0, 0.0, 500.0], [100.0, 0.0, 500.0]]
    out = _check(spec, p)
    assert out["ray_m"] < 1e-6 and not out["passed"]


def test_cells_within_the_deviation_of_a_chord_are_searched(tmp_path):
    """A 100 km spike whose quad's near corner lies 25.1 m off a 10 cm chord, diagonally:
    the quad's centre is beyond the margin's search, not the margin plus the deviation's.
    The ground is 26.8 m away; with a 30 m deviation the path may be inside it."""
    h = np.zeros((41, 41))
    h[20, 20] = 1e5
    spec = _spec(write_raster(tmp_path / "spike.tif", h), outside={"height_m": 0.0})
    corner = np.array([-1000.0 + 20.5 * CELL_M, 1000.0 - 20.5 * CELL_M]) - 50.0
    end = corner - 25.1 / np.sqrt(2.0)
    p = np.array([[end[0] - 0.1, end[1], 60.0], [end[0], end[1], 60.0]])
    out = terrain.check(spec, None, p, np.array([30.0]), np.array([0.0, 0.0, 130.0]), 23.8,
                        TOL_M)
    assert out["path_m"] < 0.0 and not out["passed"]


def test_touching_the_ground_fails_at_any_margin_and_nan_fails(tmp_path):
    h = np.zeros((41, 41))
    h[:, 20] = 300.0
    spec = _spec(write_raster(tmp_path / "ridge0.tif", h), outside={"height_m": 0.0})
    crest = -1000.0 + 20.5 * CELL_M
    p = [[crest - 40.0, 0.0, 290.0], [crest + 40.0, 0.0, 290.0]]
    for margin in (0.0, 0.005):
        assert not _check(spec, p, margin=margin, v=(0.0, 0.0, 130.0))["passed"]
    bad = _check(spec, [[0.0, 0.0, np.nan], [10.0, 0.0, 500.0]], v=(0.0, 0.0, 130.0))
    assert not bad["passed"] and "not finite" in bad["reason"]
    assert not _check(spec, [[0.0, 0.0, 500.0], [10.0, 0.0, 500.0]],
                      v=(np.nan, 0.0, 1.0))["passed"]


def test_an_episode_is_checked_against_the_raster_with_its_scenario(valley):
    """verify episode.json --scenario reads the raster too; a flown sample moved under the
    ridge fails that part (the scenario's own regions hold no terrain)."""
    from avoidopt.verify.certificate import check_episode

    folder, _, y0 = valley
    # the episode's 2.4 s and its last horizon need cells for 22.4 s of flight: a reach
    # of 3,600 m covers (3,600 - 23.8) / (1.2 x 130) = 22.9 s (3,200 m: 20.4 s, refused)
    text = (folder / "valley.yaml").read_text().replace("name: valley", "name: valley-ep")
    text = text.replace("reach_m: 3200.0", "reach_m: 3600.0")
    path = folder / "episode.yaml"
    path.write_text(text + "simulation: {duration_s: 2.4, second_guess: none}\n")
    from typer.testing import CliRunner

    res = CliRunner().invoke(app, ["simulate", str(path), "-o", str(folder / "ep")])
    assert res.exit_code == 0, res.output
    rec = json.loads((folder / "ep" / "episode.json").read_text())
    cert = check_episode(rec, scenario=str(path))
    assert cert["terrain"]["passed"], cert["terrain"]
    bad = copy.deepcopy(rec)
    k = len(bad["flown"]["t"]) // 2
    bad["flown"]["yc"][k] = y0 + 300.0  # under the north ridge (250 m), at 100 m
    cert = check_episode(bad, scenario=str(path))
    assert not cert["terrain"]["passed"] and not cert["passed"]
