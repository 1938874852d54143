"""Building footprints from GeoJSON."""

import json

import numpy as np
import pytest

from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario
from avoidopt.scenario.footprints import lonlat_to_local


def test_tangent_plane_projection():
    # 0.001 deg at 51.5 deg north: about 69.4 m east and 111.2 m north
    xy = lonlat_to_local(np.array([[0.001, 51.5], [0.0, 51.501]]), np.array([0.0, 51.5]))
    sphere = 6371008.8 * np.radians(0.001)
    assert xy[0, 0] == pytest.approx(sphere * np.cos(np.radians(51.5)), rel=5e-3)
    assert xy[1, 1] == pytest.approx(sphere, rel=5e-3)
    assert abs(xy[0, 1]) < 1e-9 and abs(xy[1, 0]) < 1e-9


def test_city_block_imports_every_building():
    sc = load_scenario("city-block")
    names = [pv.name for pv in sc.pvs]
    assert names == ["tower-a", "block-b", "l-block", "slab-c", "low-d", "angled-e",
                     "twins-0", "twins-1", "skybridge"]
    assert all(pv.kind == "prism" for pv in sc.pvs)
    assert len(sc.warnings) == 1 and "l-block" in str(sc.warnings[0])
    by = {pv.name: pv for pv in sc.pvs}
    # tower-a: 60 m square at (1500, 0), 220 m high (projected back from lon/lat)
    assert by["tower-a"].contains(np.array([1529.0, 29.0, 219.0]))
    assert not by["tower-a"].contains(np.array([1531.0, 0.0, 100.0]))
    assert not by["tower-a"].contains(np.array([1500.0, 0.0, 221.0]))
    # the L's hull fills its notch; the sky bridge starts 150 m up
    assert by["l-block"].contains(np.array([1800.0, -150.0, 10.0]))  # in the notch
    assert not by["skybridge"].contains(np.array([2500.0, 250.0, 100.0]))
    assert by["skybridge"].contains(np.array([2500.0, 250.0, 170.0]))


def _write(tmp_path, features, **imp):
    (tmp_path / "b.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                    "features": features}))
    spec = {"file": "b.geojson", **imp}
    (tmp_path / "s.yaml").write_text(json.dumps({
        "initial_state": {"zc_m": 150, "V_mps": 130}, "footprints": [spec]}))
    return tmp_path / "s.yaml"


def _square(name, h, **props):
    ring = [[0, 0], [50, 0], [50, 50], [0, 50], [0, 0]]
    return {"type": "Feature", "properties": {"name": name, "height": h, **props},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


def test_local_coordinates(tmp_path):
    sc = load_scenario(_write(tmp_path, [_square("a", 80.0)]))
    assert sc.pvs[0].contains(np.array([25.0, 25.0, 79.0]))


def test_bad_footprints_name_the_import_and_feature(tmp_path):
    notch = {"type": "Feature", "properties": {"height": 50},
             "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [100, 0], [100, 100],
                                                              [50, 20], [0, 100], [0, 0]]]}}
    path = _write(tmp_path, [_square("a", -3.0), {"type": "Feature", "properties": {},
                                                  "geometry": None}, notch],
                  nonconvex="error")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msgs = [str(p) for p in exc.value.problems]
    assert all("footprints[0]" in m and "s.yaml" in m for m in msgs)
    assert any("feature 0" in m and "> 0" in m for m in msgs)
    assert any("feature 1" in m and "no height property" in m for m in msgs)
    assert any("feature 2" in m and "not convex" in m for m in msgs)


def test_missing_geojson_and_lonlat_without_origin(tmp_path):
    (tmp_path / "s.yaml").write_text(json.dumps({
        "initial_state": {"zc_m": 150, "V_mps": 130},
        "footprints": [{"file": "nowhere.geojson"}, {"file": "x", "coordinates": "lonlat"}]}))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "s.yaml")
    msgs = [str(p) for p in exc.value.problems]
    assert any("footprints[1]" in m and "origin_lonlat" in m for m in msgs)
