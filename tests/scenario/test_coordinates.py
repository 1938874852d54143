"""Footprint coordinates checked at the boundary, and placement checked by the verifier.

An attacker's footprints: across the antimeridian, 30 km out, EPSG:3857 metres declared as
degrees, an origin at latitude 95, a tower 1e9 m out, degrees declared as metres (a 2 cm
building, or a whole site 0.02 deg wide); and a loader whose projection is doctored, which
the certificate must catch by its own reading of the file.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from pyproj import Transformer
from typer.testing import CliRunner

import avoidopt.scenario.footprints as fp
from avoidopt.cli import app
from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario
from avoidopt.verify import certify, check_episode
from tests.conftest import ROOT, footprint_scenario


def _square(cx: float, cy: float, half: float, **props) -> dict:
    ring = [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
            [cx - half, cy + half], [cx - half, cy - half]]
    return {"type": "Feature", "properties": {"height": 80.0, **props},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


_scenario = footprint_scenario  # one footprint import in tmp_path


def _refused(path: str) -> list[str]:
    """The problems ``load_scenario`` and ``avoidopt validate`` give: exit 2, no traceback."""
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    res = CliRunner().invoke(app, ["validate", path])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and isinstance(res.exception, SystemExit)
    msgs = [str(p) for p in exc.value.problems]
    assert all("\n" not in m for m in msgs)
    return msgs


def _aeqd(lon0: float, lat0: float, lonlat) -> np.ndarray:
    t = Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} "
                             "+datum=WGS84 +units=m", always_xy=True)
    return np.column_stack(t.transform(*np.asarray(lonlat, float).T))


def test_a_tower_across_the_antimeridian_is_where_it_stands(tmp_path):
    # origin at 179.99 E, tower at 179.995 W: 0.015 deg (1.67 km) east, not 40,000 km west
    path = _scenario(tmp_path, [_square(-179.995, 0.0, 0.0002, name="tower")],
                     coordinates="lonlat", origin_lonlat=[179.99, 0.0])
    pv = load_scenario(path).pvs[0]
    expected = _aeqd(179.99, 0.0, [[-179.995, 0.0]])[0]
    assert expected[0] == pytest.approx(1669.8, abs=0.5)
    assert np.linalg.norm(pv.center[:2] - expected) < 1.0
    assert pv.contains(np.array([*expected, 40.0]))
    # 0-360 longitudes wrap the same way
    same = _scenario(tmp_path, [_square(180.005, 0.0, 0.0002, name="tower")],
                     coordinates="lonlat", origin_lonlat=[179.99, 0.0])
    assert np.linalg.norm(load_scenario(same).pvs[0].center[:2] - expected) < 1.0


@pytest.mark.parametrize("origin", [(-0.1278, 51.5074), (9.289, 4.149), (-73.975, 40.743),
                                    (18.95, 69.65), (151.2, -33.9)])
@pytest.mark.parametrize("crs", [None, "EPSG:3857", "EPSG:27700"])
def test_a_tower_30_km_out_is_where_it_stands(tmp_path, origin, crs):
    """pyproj's aeqd, not a tangent plane (100 m off 30 km from a London origin)."""
    lon0, lat0 = origin
    east, north = 30000.0 * np.cos(0.6), 30000.0 * np.sin(0.6)
    to_file = Transformer.from_crs(f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +datum=WGS84 "
                                   "+units=m", crs or "EPSG:4326", always_xy=True)
    ring = np.column_stack(to_file.transform(*np.array(_square(east, north, 20.0)[
        "geometry"]["coordinates"][0]).T))
    feat = _square(0.0, 0.0, 1.0, name="tower")
    feat["geometry"]["coordinates"] = [ring.tolist()]
    imp = {"coordinates": "crs", "crs": crs} if crs else {"coordinates": "lonlat"}
    pv = load_scenario(_scenario(tmp_path, [feat], origin_lonlat=list(origin), **imp)).pvs[0]
    assert np.linalg.norm(pv.center[:2] - [east, north]) < 0.01
    assert pv.contains(np.array([east + 19.99, north - 19.99, 40.0]))
    assert not pv.contains(np.array([east + 20.01, north, 40.0]))


def test_web_mercator_metres_declared_lonlat_are_refused(tmp_path):
    feats = [_square(-14000.0 + 100 * k, 6710000.0, 20.0) for k in range(30)]
    msgs = _refused(_scenario(tmp_path, feats, coordinates="lonlat",
                              origin_lonlat=[-0.13, 51.5]))
    assert len(msgs) == 1  # one line for the import, naming its features
    assert "footprints[0]" in msgs[0] and "features 0, 1, 2" in msgs[0]
    assert "projected metres" in msgs[0] and "coordinates: crs" in msgs[0]
    assert "EPSG:3857" in msgs[0]
    # the remedy works: the same file as crs: EPSG:3857 lands in London
    sc = load_scenario(_scenario(tmp_path, feats[:1], coordinates="crs", crs="EPSG:3857",
                                 origin_lonlat=[-0.13, 51.5]))
    assert np.linalg.norm(sc.pvs[0].center[:2]) < 2000.0


def test_a_latitude_beyond_90_is_refused(tmp_path):
    msgs = _refused(_scenario(tmp_path, [_square(-0.1278, 95.0, 0.0002)],
                              coordinates="lonlat", origin_lonlat=[-0.13, 51.5]))
    assert "footprints[0]" in msgs[0] and "latitude 94.9998 is beyond +-90" in msgs[0]


@pytest.mark.parametrize("origin, says", [
    ([-0.13, 95.0], "latitude 95 is beyond +-90"),
    ([-14000.0, 6710000.0], "not projected metres"),
    ([-0.13, 90.0], "a pole has no east"),
    ([200.0, 51.5], "within [-180, 180] (-160)"),
])
def test_an_origin_off_the_earth_is_refused(tmp_path, origin, says):
    msgs = _refused(_scenario(tmp_path, [_square(-0.1278, 51.5074, 0.0002)],
                              coordinates="lonlat", origin_lonlat=origin))
    assert len(msgs) == 1 and "footprints[0].origin_lonlat" in msgs[0] and says in msgs[0]


def test_an_unknown_crs_is_an_input_error(tmp_path):
    msgs = _refused(_scenario(tmp_path, [_square(0.0, 0.0, 25.0)] * 3, coordinates="crs",
                              crs="EPSG:999999", origin_lonlat=[0.0, 0.0]))
    assert len(msgs) == 1 and "features 0, 1, 2" in msgs[0] and "unknown to pyproj" in msgs[0]


def test_an_origin_far_from_its_buildings_is_refused(tmp_path):
    # [lat, lon] for [lon, lat]: London's buildings 5,700 km from the origin
    msgs = _refused(_scenario(tmp_path, [_square(-0.1278, 51.5074, 0.0002)],
                              coordinates="lonlat", origin_lonlat=[51.5074, -0.1278]))
    assert "footprints[0]" in msgs[0] and "origin_lonlat" in msgs[0]


def test_a_local_footprint_beyond_the_pv_limit_is_refused(tmp_path):
    msgs = _refused(_scenario(tmp_path, [_square(1e9, 0.0, 25.0, name="far"),
                                         _square(0.0, 0.0, 25.0, name="near")]))
    assert len(msgs) == 1
    assert "footprints[0]: b.geojson feature 0:" in msgs[0] and "1e+07 m" in msgs[0]


def test_degrees_declared_local_are_refused(tmp_path):
    msgs = _refused(_scenario(tmp_path, [_square(-0.1278, 51.5074, 0.0002)]))
    assert "footprints[0]" in msgs[0] and "look like degrees" in msgs[0]
    assert "coordinates: lonlat" in msgs[0] and "origin_lonlat" in msgs[0]


def test_degrees_of_a_large_site_declared_local_are_refused(tmp_path):
    # a depot 0.02 deg wide (1.4 x 2.2 km) read as metres: a 2 cm building, 0.0004 m^2
    ring = [[-0.13, 51.5], [-0.11, 51.5], [-0.11, 51.52], [-0.13, 51.52], [-0.13, 51.5]]
    depot = {"type": "Feature", "properties": {"name": "depot", "height": 40},
             "geometry": {"type": "Polygon", "coordinates": [ring]}}
    msgs = _refused(_scenario(tmp_path, [depot, _square(-0.12, 51.51, 0.001)]))
    assert len(msgs) == 1 and "features 0, 1" in msgs[0] and "look like degrees" in msgs[0]
    msgs = _refused(_scenario(tmp_path, [depot]))
    assert "feature 0: every corner within [-180, 180] x [-90, 90]" in msgs[0]
    assert "every footprint under 1 m^2 (the largest 0.0004 m^2)" in msgs[0]


def test_small_buildings_in_real_local_metres_load(tmp_path):
    # a 0.6 m^2 kiosk near the origin loads beside a real building; alone, only far out
    kiosk = _square(3.0, 2.0, 0.4, name="kiosk")
    assert len(load_scenario(_scenario(tmp_path, [kiosk, _square(40.0, 0.0, 10.0)])).pvs) == 2
    assert len(load_scenario(_scenario(tmp_path, [_square(300.0, 2.0, 0.4)])).pvs) == 1
    assert "look like degrees" in _refused(_scenario(tmp_path, [kiosk]))[0]


def _shifted(monkeypatch, east_m: float) -> None:
    """The loader's projection doctored: every building ``east_m`` metres east."""
    honest = fp.lonlat_to_local
    monkeypatch.setattr(fp, "lonlat_to_local",
                        lambda lonlat, origin: honest(lonlat, origin) + [east_m, 0.0])


@pytest.fixture
def city_block(tmp_path):
    """A copy of the city-block scenario and its GeoJSON (its regions read the file)."""
    for name in ("city-block.yaml", "city-block.geojson"):
        shutil.copy(ROOT / "scenarios" / name, tmp_path / name)
    return str(tmp_path / "city-block.yaml")


def test_a_doctored_placement_fails_the_certificate(solved, city_block, monkeypatch,
                                                    tmp_path):
    _, _, rec = solved("city-block")
    cert = certify(rec, scenario=city_block)
    assert cert["scenario"]["placement"]["passed"] and cert["passed"]
    assert cert["scenario"]["placement"]["imports"][0]["worst_m"] < 1.0
    _shifted(monkeypatch, 200.0)
    cert = certify(rec, scenario=city_block)
    placement = cert["scenario"]["placement"]
    assert not placement["passed"] and not cert["scenario"]["passed"] and not cert["passed"]
    assert {"tower-a", "block-b", "skybridge"} <= set(placement["misplaced"])
    off = placement["imports"][0]["misplaced"]["tower-a"]["off_m"]
    assert off == pytest.approx(200.0, abs=2.0)
    # and so says `avoidopt verify --scenario`, naming them
    (tmp_path / "result.json").write_text(json.dumps(rec))
    res = CliRunner().invoke(app, ["verify", str(tmp_path / "result.json"), "--scenario",
                                   city_block, "--json"])
    assert res.exit_code == 1
    said = json.loads(res.stdout)["certificate"]["scenario"]["placement"]
    assert not said["passed"] and "tower-a" in said["misplaced"]
    res = CliRunner().invoke(app, ["verify", str(tmp_path / "result.json"), "--scenario",
                                   city_block])
    assert res.exit_code == 1 and "buildings where their" in res.output


def test_a_doctored_placement_fails_the_episode_check(city_block, monkeypatch):
    # the placement check needs no real flight: two samples of level flight at 150 m
    rec = {"prohibited_volumes": [], "flown": {k: [0.0, 0.0] for k in (
        "yc", "gamma", "chi", "alpha", "mu", "throttle")}}
    rec["flown"] |= {"t": [0.0, 0.1], "xc": [0.0, 13.0], "zc": [150.0, 150.0],
                     "V": [130.0, 130.0]}
    honest = check_episode(rec, scenario=city_block)["placement"]
    _shifted(monkeypatch, 30.0)
    doctored = check_episode(rec, scenario=city_block)
    assert honest["passed"] and not doctored["placement"]["passed"]
    assert not doctored["passed"] and "tower-a" in doctored["placement"]["misplaced"]


def test_a_utm_easting_pyproj_cannot_take_to_wgs84_is_one_line(tmp_path, recwarn):
    """Issue 48: a UTM easting of 5e7 m (pyproj gives inf) was 'footprint has zero area'
    plus shapely's RuntimeWarning on the terminal."""
    path = _scenario(tmp_path, [_square(5e7, 5e6, 15.0)], coordinates="crs",
                     crs="EPSG:32632", origin_lonlat=[9.0, 45.0])
    msgs = _refused(path)
    assert len(msgs) == 1 and "cannot be projected" in msgs[0] and "feature 0" in msgs[0]
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
