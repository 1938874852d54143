"""Building footprints from GeoJSON."""

import json

import numpy as np
import pytest

from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario
from avoidopt.scenario.footprints import lonlat_to_local
from tests.conftest import ROOT


def test_azimuthal_projection():
    # 0.001 deg at 51.5 deg north: about 69.4 m east and 111.2 m north; a point due east
    # on the parallel is a little north of the tangent plane's east (0.47 mm here)
    xy = lonlat_to_local(np.array([[0.001, 51.5], [0.0, 51.501]]), np.array([0.0, 51.5]))
    sphere = 6371008.8 * np.radians(0.001)
    assert xy[0, 0] == pytest.approx(sphere * np.cos(np.radians(51.5)), rel=5e-3)
    assert xy[1, 1] == pytest.approx(sphere, rel=5e-3)
    assert 0 < xy[0, 1] < 1e-3 and abs(xy[1, 0]) < 1e-9


def test_city_block_imports_every_building():
    sc = load_scenario("city-block")
    names = [pv.name for pv in sc.pvs]
    assert names == ["tower-a", "block-b", "l-block/1", "l-block/2", "slab-c", "low-d",
                     "angled-e", "twins/1", "twins/2", "skybridge"]
    assert all(pv.kind == "prism" for pv in sc.pvs)
    assert not sc.warnings
    by = {pv.name: pv for pv in sc.pvs}
    # tower-a: 60 m square at (1500, 0), 220 m high (projected back from lon/lat)
    assert by["tower-a"].contains(np.array([1529.0, 29.0, 219.0]))
    assert not by["tower-a"].contains(np.array([1531.0, 0.0, 100.0]))
    assert not by["tower-a"].contains(np.array([1500.0, 0.0, 221.0]))
    # the L's notch is open sky now; the sky bridge's roof is 180 m, its base 150 m
    notch = np.array([1800.0, -150.0, 10.0])
    assert not any(by[f"l-block/{k}"].contains(notch) for k in (1, 2))
    assert not by["skybridge"].contains(np.array([2500.0, 250.0, 100.0]))
    assert by["skybridge"].contains(np.array([2500.0, 250.0, 170.0]))
    assert not by["skybridge"].contains(np.array([2500.0, 250.0, 181.0]))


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
    flat = {"type": "Feature", "properties": {"height": 50},
            "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [20, 0],
                                                             [0, 0]]]}}
    path = _write(tmp_path, [_square("a", -3.0), {"type": "Feature", "properties": {},
                                                  "geometry": None}, notch,
                             _square("b", "tall"), flat, _square("c", 10, min_height=20)],
                  nonconvex="error")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msgs = [str(p) for p in exc.value.problems]
    assert all("footprints[0]" in m and "s.yaml" in m for m in msgs)
    assert len(msgs) == 6 and all("\n" not in m for m in msgs)
    assert any("feature 0" in m and "above the base" in m for m in msgs)
    assert any("feature 1" in m and "no height" in m and "default_height_m" in m for m in msgs)
    assert any("feature 2" in m and "not convex" in m for m in msgs)
    assert any("feature 3" in m and "'tall' is not a length" in m for m in msgs)
    assert any("feature 4" in m and "zero area" in m for m in msgs)
    assert any("feature 5" in m and "roof (10 m) must be above the base (20 m)" in m
               for m in msgs)


def test_missing_geojson_and_lonlat_without_origin(tmp_path):
    (tmp_path / "s.yaml").write_text(json.dumps({
        "initial_state": {"zc_m": 150, "V_mps": 130},
        "footprints": [{"file": "nowhere.geojson"}, {"file": "x", "coordinates": "lonlat"}]}))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "s.yaml")
    msgs = [str(p) for p in exc.value.problems]
    assert any("footprints[1]" in m and "origin_lonlat" in m for m in msgs)


# ---- real footprints: non-convex rings, courtyards, OSM's tags and names (issue 32) ----

L_RING = [[0, 0], [60, 0], [60, 20], [20, 20], [20, 80], [0, 80], [0, 0]]
U_RING = [[0, 0], [90, 0], [90, 70], [65, 70], [65, 25], [25, 25], [25, 70], [0, 70], [0, 0]]
COURTYARD = [[[0, 0], [100, 0], [100, 80], [0, 80], [0, 0]],
             [[30, 20], [30, 60], [70, 60], [70, 20], [30, 20]]]
# an OSM-like ring: many vertices, near-collinear ones, a notch and a spike
JAGGED = [[0, 0], [10, 0.001], [20, 0], [40, 0], [40, 15], [42, 15], [42, 30], [25, 30],
          [25, 12], [18, 12], [18, 31], [0, 31], [0, 0]]


def _feature(rings, **props):
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "Polygon", "coordinates": rings}}


def _pieces_cover(sc, footprint, prefix):
    """The prisms named ``prefix``/k: convex, inside the footprint, union equal to it."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    pvs = [pv for pv in sc.pvs if pv.name == prefix or pv.name.startswith(prefix + "/")]
    polys = []
    for pv in pvs:
        H = pv.atoms[0].H  # the prism's faces: take the footprint back from its vertices
        assert pv.kind == "prism" and pv.atoms[0].norm == "halfspace"
        A = H[np.abs(H[:, 2]) < 1e-12][:, :2]
        b = 1.0 + A @ pv.center[:2]  # H (p - c) <= 1 on the walls
        from scipy.spatial import HalfspaceIntersection

        hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), pv.center[:2])
        polys.append(Polygon(hs.intersections).convex_hull)
    shape = footprint
    union = unary_union(polys)
    assert union.symmetric_difference(shape).area <= 1e-6 * shape.area
    assert all(p.difference(shape).area <= 1e-9 * shape.area for p in polys)
    assert sum(p.area for p in polys) == pytest.approx(shape.area, rel=1e-6)  # no overlap
    return pvs


@pytest.mark.parametrize("rings, least", [([L_RING], 2), ([U_RING], 3), (COURTYARD, 4),
                                          ([JAGGED], 3)],
                         ids=["L", "U", "courtyard", "jagged"])
def test_nonconvex_and_holed_footprints_are_covered_exactly(tmp_path, rings, least):
    from shapely.geometry import Polygon

    sc = load_scenario(_write(tmp_path, [_feature(rings, name="b", height=30)]))
    pvs = _pieces_cover(sc, Polygon(rings[0], rings[1:]), "b")
    assert least <= len(pvs) <= 4 * least  # Hertel-Mehlhorn's bound
    assert [pv.name for pv in pvs] == [f"b/{k}" for k in range(1, len(pvs) + 1)]
    if len(rings) > 1:  # the courtyard is open sky, its walls are not
        assert not any(pv.contains(np.array([50.0, 40.0, 10.0])) for pv in sc.pvs)
        assert any(pv.contains(np.array([10.0, 40.0, 10.0])) for pv in sc.pvs)


def test_the_hull_remains_an_option_with_one_warning(tmp_path):
    sc = load_scenario(_write(tmp_path, [_feature([L_RING], name="a", height=30),
                                         _feature([U_RING], name="b", height=30)],
                              nonconvex="hull"))
    assert [pv.name for pv in sc.pvs] == ["a", "b"]
    assert len(sc.warnings) == 1 and "2 non-convex footprints" in str(sc.warnings[0])
    assert sc.pvs[0].contains(np.array([30.0, 40.0, 10.0]))  # the notch, filled


def test_heights_as_osm_tags_them(tmp_path):
    feats = [_feature([L_RING], name="tagged", height=35, min_height=10),
             _feature([L_RING], name="units", height="40 ft", min_height="3 m"),
             _feature([L_RING], name="levels", **{"building:levels": "4",
                                                  "building:min_level": 1}),
             _feature([L_RING], name="untagged", height=" ", **{"building:levels": None}),
             _feature([L_RING], name="comma", height="12,5")]
    sc = load_scenario(_write(tmp_path, feats, default_height_m=9.0, level_height_m=3.5))
    top = {}
    for pv in sc.pvs:
        H = pv.atoms[0].H
        up, down = H[:, 2].argmax(), H[:, 2].argmin()
        top.setdefault(pv.name.split("/")[0], set()).add(
            (round(pv.center[2] + 1 / H[down, 2], 6), round(pv.center[2] + 1 / H[up, 2], 6)))
    assert top == {"tagged": {(10.0, 35.0)}, "units": {(3.0, round(40 * 0.3048, 6))},
                   "levels": {(3.5, 14.0)}, "untagged": {(0.0, 9.0)}, "comma": {(0.0, 12.5)}}


def test_blank_and_repeated_names_become_unique(tmp_path):
    sq = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]
    feats = [_feature([sq], name=" ", osm_id=11, height=5),
             _feature([sq], name=" ", osm_id=12, height=5),
             _feature([sq], name="Hall", osm_id=13, height=5),
             _feature([sq], name="Hall", osm_id=14, height=5),
             _feature([sq], height=5),
             {**_feature([L_RING], name="Hall", height=5), "id": "way/99"}]
    sc = load_scenario(_write(tmp_path, feats))
    names = [pv.name for pv in sc.pvs]
    assert names == ["b-11", "b-12", "Hall", "Hall-14", "b-4", "Hall-way-99/1", "Hall-way-99/2"]


def test_an_invalid_footprint_is_repaired_with_a_warning_or_refused(tmp_path):
    bowtie = [[0, 0], [40, 40], [40, 0], [0, 40], [0, 0]]  # self-intersecting
    sc = load_scenario(_write(tmp_path, [_feature([bowtie], name="bow", height=20)]))
    assert len(sc.pvs) == 2 and "repaired" in str(sc.warnings[0])
    assert sum(1 for pv in sc.pvs if pv.contains(np.array([5.0, 20.0, 10.0]))) == 1
    assert not any(pv.contains(np.array([20.0, 5.0, 10.0])) for pv in sc.pvs)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(_write(tmp_path, [_feature([bowtie], name="bow", height=20)],
                             invalid="error"))
    assert "feature 0" in str(exc.value.problems[0]) and "invalid" in str(exc.value.problems[0])


def test_a_projected_crs_goes_through_pyproj(tmp_path):
    from pyproj import Transformer

    # the same 50 m square in UTM zone 32N (Buea lies in it) and in lon/lat
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    origin = (9.289, 4.149)
    x0, y0 = to_utm.transform(*origin)
    ring = [[x0, y0], [x0 + 50, y0], [x0 + 50, y0 + 50], [x0, y0 + 50], [x0, y0]]
    sc = load_scenario(_write(tmp_path, [_feature([ring], name="sq", height=20)],
                              coordinates="crs", crs="EPSG:32632", origin_lonlat=origin))
    # UTM's scale factor near the zone's edge is about 1.0001: the square is 50 m +- 2 cm
    assert sc.pvs[0].contains(np.array([49.9, 49.9, 10.0]))
    assert not sc.pvs[0].contains(np.array([50.2, 25.0, 10.0]))


BUEA = ROOT / "scenarios" / "buea-campus.geojson"


def test_the_real_buea_campus_imports_whole():
    """961 real OSM buildings: blank names, no heights, non-convex rings and a courtyard."""
    from shapely.geometry import shape

    from avoidopt.scenario.footprints import lonlat_to_local

    sc = load_scenario("buea-campus")
    features = json.loads(BUEA.read_text())["features"]
    names = {pv.name.split("/")[0] for pv in sc.pvs}
    assert len(names) == len(features) == 961
    assert len({pv.name for pv in sc.pvs}) == len(sc.pvs)
    origin = np.array(sc.footprints[0].origin_lonlat)
    # every footprint, convex or not, is covered exactly by its pieces (checked for the
    # non-convex and holed ones, each against the raw GeoJSON polygon)
    import shapely

    split = 0
    by_index = {}
    for pv in sc.pvs:
        by_index.setdefault(pv.name.split("/")[0], []).append(pv)
    order = list(dict.fromkeys(pv.name.split("/")[0] for pv in sc.pvs))
    for feat, name in zip(features, order, strict=True):
        geom = shapely.transform(shape(feat["geometry"]), lambda c: lonlat_to_local(c, origin))
        if len(by_index[name]) > 1 or geom.interiors:
            _pieces_cover(sc, shapely.make_valid(geom), name)
            split += 1
    assert split >= 100


def test_an_empty_feature_collection_is_a_warning_naming_its_file(tmp_path):
    """Before: exit 0, no warning, 0 PVs (issue 48)."""
    from typer.testing import CliRunner

    from avoidopt.cli import app

    (tmp_path / "none.geojson").write_text('{"type": "FeatureCollection", "features": []}')
    (tmp_path / "s.yaml").write_text("initial_state: {zc_m: 150, V_mps: 130}\n"
                                     "footprints:\n  - {file: none.geojson}\n")
    res = CliRunner().invoke(app, ["validate", str(tmp_path / "s.yaml")])
    assert res.exit_code == 0
    assert "none.geojson has no features: no buildings imported from it" in res.output


def test_points_and_lines_of_an_overpass_export_can_be_skipped(tmp_path):
    """An overpass-turbo export holds entrances and shops as Points: 47 errors (issue 47, 13)."""
    shop = {"type": "Feature", "properties": {"shop": "bakery"},
            "geometry": {"type": "Point", "coordinates": [10.0, 10.0]}}
    fence = {"type": "Feature", "properties": {"barrier": "fence"},
             "geometry": {"type": "LineString", "coordinates": [[0, 0], [60, 0]]}}
    features = [_square("a", 80.0), shop, shop, fence]
    with pytest.raises(ScenarioError) as exc:  # not asked: each one an error, with the remedy
        load_scenario(_write(tmp_path, features))
    msgs = [str(p) for p in exc.value.problems]
    assert len(msgs) == 3 and "skip: [Point] leaves such features out" in msgs[0]
    sc = load_scenario(_write(tmp_path, features, skip=["Point", "LineString"]))
    assert [pv.name for pv in sc.pvs] == ["a"]
    (warning,) = [str(w) for w in sc.warnings]
    assert "footprints[0].skip" in warning
    assert "skipped 3 features of b.geojson: 1 LineString, 2 Point" in warning


def test_a_geometry_collection_is_never_skipped(tmp_path):
    """It may hold a building: skipping it dropped a 200 m tower, counted as one collection."""
    tower = {"type": "Feature", "properties": {"name": "t", "height": 200},
             "geometry": {"type": "GeometryCollection", "geometries": [
                 {"type": "Polygon", "coordinates": [[[0, 0], [50, 0], [50, 50], [0, 50],
                                                      [0, 0]]]}]}}
    with pytest.raises(ScenarioError, match="skip"):
        load_scenario(_write(tmp_path, [tower], skip=["GeometryCollection"]))
    with pytest.raises(ScenarioError, match="GeometryCollection"):
        load_scenario(_write(tmp_path, [tower]))
