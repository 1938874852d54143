"""The placement check against loaders with bugs: each simulated in this process.

A flat-earth projection, a dropped convex piece, a misread roof, a MultiPolygon read as
its first part, a self-crossing ring kept as one lobe: the verifier's own reading of the
raw GeoJSON (its projection, its cover of the outline, its parser of the height tags)
must fail each, and pass the honest loader on the shipped scenarios.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from pyproj import Transformer

import avoidopt.scenario.footprints as fp
from avoidopt.scenario import load_scenario
from avoidopt.scenario.coordinates import to_local
from avoidopt.verify import check_episode
from avoidopt.verify.placement import _projection, check_placement, metres, tolerance_m
from avoidopt.verify.regions import regions_of
from tests.conftest import ROOT, footprint_scenario

LONDON = (-0.1278, 51.5074)


def _ring(cx: float, cy: float, half: float) -> list[list[float]]:
    return [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
            [cx - half, cy + half], [cx - half, cy - half]]


def _feature(geometry: dict, **props) -> dict:
    return {"type": "Feature", "properties": {"name": "B", "height": 80.0, **props},
            "geometry": geometry}


_scenario = footprint_scenario  # one footprint import in tmp_path


def _placement(path: str) -> dict:
    sc = load_scenario(path)
    return check_placement(sc, regions_of(sc))


def _tangent_plane(lonlat, origin) -> np.ndarray:
    """The loader's former projection: flat earth, the WGS84 radii at the origin."""
    a, e2 = 6378137.0, 6.69437999014e-3
    lon0, lat0 = np.radians(np.asarray(origin, float))
    w = np.sqrt(1.0 - e2 * np.sin(lat0) ** 2)
    d = np.radians(np.asarray(lonlat, float)) - [lon0, lat0]
    return np.column_stack([a / w * np.cos(lat0) * d[:, 0], a * (1 - e2) / w**3 * d[:, 1]])


@pytest.mark.parametrize("lat0", [0.0, 4.149, 40.743, 51.5074, 70.0, -33.9])
@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:27700", "EPSG:3857"])
def test_the_two_routes_of_the_projection_agree_to_nanometres(lat0, crs):
    """The loader's aeqd transformer and the verifier's geodesic: 1 to 100 km out."""
    lon0 = 179.99 if lat0 == 0.0 and crs == "EPSG:4326" else LONDON[0]  # the antimeridian
    from_plane = Transformer.from_crs(f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} "
                                      "+datum=WGS84 +units=m", crs, always_xy=True)
    rng = np.random.default_rng(7)
    for d_m in (1e3, 1e4, 1e5):
        th, r = rng.uniform(0, 2 * np.pi, 200), d_m * rng.uniform(0.5, 1.0, 200)
        raw = np.column_stack(from_plane.transform(r * np.cos(th), r * np.sin(th)))
        imp = type("Imp", (), {"coordinates": "lonlat" if crs == "EPSG:4326" else "crs",
                               "crs": crs, "origin_lonlat": [lon0, lat0]})
        off = np.hypot(*(_projection(imp)(raw) - to_local(raw, crs, [lon0, lat0])).T)
        assert off.max() < 1e-7 and off.max() < 1e-5 * tolerance_m(d_m)


@pytest.fixture
def city_block(tmp_path):
    for name in ("city-block.yaml", "city-block.geojson"):
        (tmp_path / name).write_text((ROOT / "scenarios" / name).read_text())
    return str(tmp_path / "city-block.yaml")


def test_a_flat_earth_loader_is_caught_within_3_km(city_block, monkeypatch):
    honest = _placement(city_block)
    assert honest["passed"] and honest["imports"][0]["worst_m"] < 1e-6
    monkeypatch.setattr(fp, "lonlat_to_local", _tangent_plane)
    flat = _placement(city_block)  # 1.5 to 3 km from a London origin: 0.3 to 1 m off
    assert not flat["passed"] and {"tower-a", "block-b"} <= set(flat["misplaced"])
    assert 0.2 < flat["imports"][0]["worst_m"] < 2.0


def test_a_flat_earth_loader_30_km_out_fails_the_certificate(tmp_path, monkeypatch):
    """The attacker's far tower: 100 m south on the tangent plane, a plan through it."""
    to_ll = Transformer.from_crs(f"+proj=aeqd +lat_0={LONDON[1]} +lon_0={LONDON[0]} "
                                 "+datum=WGS84 +units=m", "EPSG:4326", always_xy=True)
    ring = np.column_stack(to_ll.transform(*np.array(_ring(32000.0, 0.0, 20.0)).T))
    path = _scenario(tmp_path, [_feature({"type": "Polygon", "coordinates": [ring.tolist()]},
                                         name="tower", height=300.0)],
                     coordinates="lonlat", origin_lonlat=list(LONDON))
    assert _placement(path)["passed"]
    monkeypatch.setattr(fp, "lonlat_to_local", _tangent_plane)
    rec = {"prohibited_volumes": [], "flown": {k: [0.0, 0.0] for k in (
        "yc", "gamma", "chi", "alpha", "mu", "throttle")}}
    rec["flown"] |= {"t": [0.0, 0.1], "xc": [0.0, 13.0], "zc": [150.0, 150.0],
                     "V": [130.0, 130.0]}
    out = check_episode(rec, scenario=path)
    off = out["placement"]["imports"][0]["misplaced"]["tower"]["off_m"]
    assert not out["passed"] and off == pytest.approx(101.0, abs=3.0)


H = [(-60, -120), (60, -120), (60, -100), (20, -100), (20, 100), (60, 100), (60, 120),
     (-60, 120), (-60, 100), (-20, 100), (-20, -100), (-60, -100), (-60, -120)]
"""An H-shaped footprint (m): two bars 120 x 20 m joined by a 40 x 200 m crossbar."""


def test_a_dropped_convex_piece_is_caught(tmp_path, monkeypatch):
    path = _scenario(tmp_path, [_feature({"type": "Polygon", "coordinates": [H]})])
    assert _placement(path)["passed"]
    real = fp.convex_pieces
    monkeypatch.setattr(fp, "convex_pieces", lambda poly: [
        p for p in real(poly) if not p.contains(shapely.Point(0.0, 0.0))])
    out = _placement(path)
    imp = out["imports"][0]
    assert not out["passed"] and imp["worst_m"] < 1e-9  # every corner still on the outline
    gap = next(iter(imp["uncovered"].values()))
    assert gap["uncovered_m2"] == pytest.approx(40 * 200, rel=1e-2)
    assert gap["area_m2"] == pytest.approx(12800.0)


def test_a_multipolygon_read_as_its_first_part_is_caught(tmp_path, monkeypatch):
    geom = {"type": "MultiPolygon", "coordinates": [[_ring(-60, 90, 60)], [_ring(0, 0, 30)]]}
    path = _scenario(tmp_path, [_feature(geom)])
    assert _placement(path)["passed"]
    real = fp._geometry
    monkeypatch.setattr(fp, "_geometry", lambda g, spec: real(
        {"type": "Polygon", "coordinates": g["coordinates"][0]}, spec))
    out = _placement(path)
    assert not out["passed"] and out["misplaced"] == ["B"]
    assert out["imports"][0]["uncovered"]["B"]["uncovered_m2"] > 3000.0


def test_the_overlap_of_two_parts_is_building(tmp_path):
    """``make_valid`` of a whole MultiPolygon reads the overlap of its parts as a hole."""
    geom = {"type": "MultiPolygon", "coordinates": [[_ring(0, 0, 10)], [_ring(10, 10, 10)]]}
    path = _scenario(tmp_path, [_feature(geom)])
    sc = load_scenario(path)
    assert any(pv.contains(np.array([5.0, 5.0, 40.0])) for pv in sc.pvs)  # the overlap
    assert check_placement(sc, regions_of(sc))["passed"]


def test_a_self_crossing_ring_kept_as_one_lobe_is_caught(tmp_path, monkeypatch):
    bowtie = [[-40, -40], [40, -40], [-100, 300], [100, 300], [-40, -40]]
    path = _scenario(tmp_path, [_feature({"type": "Polygon", "coordinates": [bowtie]})])
    assert _placement(path)["passed"]
    real = shapely.make_valid  # the loader's repair broken (the verifier uses none)
    monkeypatch.setattr(shapely, "make_valid", lambda g, *a, **k: max(
        shapely.get_parts(real(g, *a, **k)), key=lambda q: q.area))
    out = _placement(path)
    assert not out["passed"] and out["misplaced"] == ["B"]
    assert out["imports"][0]["uncovered"]["B"]["uncovered_m2"] > 3000.0


def test_a_misread_roof_or_base_is_caught(tmp_path, monkeypatch):
    path = _scenario(tmp_path, [_feature({"type": "Polygon", "coordinates": [H]},
                                         height="80 m", min_height="10")])
    assert _placement(path)["passed"]
    real = fp.heights_m
    monkeypatch.setattr(fp, "heights_m", lambda props, spec: (lambda b, r: (b, r - 50.0))(
        *real(props, spec)))
    out = _placement(path)["imports"][0]
    assert not out["passed"] and set(out["heights"]) == {"B/1", "B/2", "B/3"}
    assert out["heights"]["B/1"]["top_m"] == pytest.approx(30.0)
    assert out["heights"]["B/1"]["tagged_roof_m"] == 80.0
    assert out["misplaced"] == {} and out["uncovered"] == {}
    monkeypatch.setattr(fp, "heights_m", lambda props, spec: (0.0, real(props, spec)[1]))
    assert _placement(path)["imports"][0]["heights"]["B/2"]["tagged_base_m"] == 10.0


@pytest.mark.parametrize("props, imp, base, roof", [
    ({"height": 12}, {}, 0.0, 12.0),
    ({"height": "12"}, {}, 0.0, 12.0),
    ({"height": "12 m", "min_height": "2.5"}, {}, 2.5, 12.0),
    ({"height": "12,5"}, {}, 0.0, 12.5),
    ({"height": "40 ft"}, {}, 0.0, 12.192),
    ({"height": "12'6\""}, {}, 0.0, 3.81),
    ({"building:levels": "4", "building:min_level": 1}, {"level_height_m": 3.5}, 3.5, 14.0),
    ({"building:levels": "0"}, {"default_height_m": 9.0}, 0.0, 9.0),
    ({"height": " "}, {"default_height_m": 9.0}, 0.0, 9.0),
    ({"top": "30"}, {"height_property": "top"}, 0.0, 30.0),
])
def test_heights_as_the_verifier_reads_the_tags(tmp_path, props, imp, base, roof):
    feat = _feature({"type": "Polygon", "coordinates": [_ring(0, 0, 10)]}, **props)
    del feat["properties"]["height"]
    feat["properties"] |= props
    out = _placement(_scenario(tmp_path, [feat], **imp))
    sc = load_scenario(_scenario(tmp_path, [feat], **imp))
    assert out["passed"], out
    assert sc.pvs[0].contains(np.array([0.0, 0.0, roof - 1e-3]))
    assert not sc.pvs[0].contains(np.array([0.0, 0.0, roof + 1e-3]))
    assert (base == 0.0) or not sc.pvs[0].contains(np.array([0.0, 0.0, base - 1e-3]))


def test_a_tag_the_verifier_cannot_read_fails(tmp_path, monkeypatch):
    feat = _feature({"type": "Polygon", "coordinates": [_ring(0, 0, 10)]}, height="tall")
    real = fp.length_m
    monkeypatch.setattr(fp, "length_m", lambda v: 60.0 if v == "tall" else real(v))
    out = _placement(_scenario(tmp_path, [feat]))["imports"][0]
    assert not out["passed"]
    assert "cannot read" in out["heights"]["B"]["reason"]
    assert "'height'" in out["heights"]["B"]["reason"]
    with pytest.raises(ValueError):
        metres("tall")


@pytest.mark.parametrize("name", ["city-block", "buea-campus"])
def test_the_shipped_footprints_pass(name):
    out = _placement(str(ROOT / "scenarios" / f"{name}.yaml"))
    imp = out["imports"][0]
    assert out["passed"] and imp["worst_m"] < 1e-6 and not imp["unplaced_features"]


def test_the_features_an_import_skips_are_left_out_and_no_others(tmp_path):
    """``skip: [Point]`` solved and certified, but ``verify --scenario`` failed every such
    scene: the verifier's own reading wanted a building for the skipped shop."""
    shop = _feature({"type": "Point", "coordinates": [0.0, 0.0]})
    tower = _feature({"type": "Polygon", "coordinates": [_ring(800.0, 0.0, 40.0)]})
    path = _scenario(tmp_path, [tower, shop], skip=["Point"])
    out = _placement(path)
    assert out["passed"], out
    assert out["imports"][0]["skipped_features"] == [1]
    assert out["imports"][0]["unplaced_features"] == []
    # a loader that dropped the tower too is still caught: skip names points only
    sc = load_scenario(path)
    assert not check_placement(sc, [])["passed"]
