"""One naming everywhere (issue 46, item 1): the verifier names a scenario's PVs as the
loader does, keeps every result, and a namesake can never hide a PV on the path.

Each case is a doctored record: the honest hemisphere plan, with the scenario grown by a
box on the plan's path and a far building of the same name, and the record listing every
PV of that scenario as the loader names them. It flies 30 m deep through the box.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidopt.cli import app
from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario
from tests.conftest import ROOT

NODE = 25
"""The plan's node the box is put on."""


def _square(x: float, y: float, half: float) -> list:
    return [[[x - half, y - half], [x + half, y - half], [x + half, y + half],
             [x - half, y + half], [x - half, y - half]]]


def _feature(x: float, y: float, height: float, half: float = 20.0, **props) -> dict:
    """A square footprint ``2 half`` wide (m) about ``(x, y)``, its roof at ``height``."""
    return {"type": "Feature", "properties": {"height": height, **props},
            "geometry": {"type": "Polygon", "coordinates": _square(x, y, half)}}


def _write_geojson(path, features) -> None:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))


def _scene(tmp_path, p, box: str | None | bool, imports: list[tuple[str, list]],
           extra: str = "") -> str:
    """hemisphere.yaml with a 60 m box at ``p`` (``box``: its name, None for none given,
    False for no box), local-metre footprint imports, and ``extra`` top-level YAML."""
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    if box is not False:
        name = f"name: {box}, " if box else ""
        text += (f"  - {{{name}kind: box, center_m: [{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}], "
                 "size_m: [60, 60, 60]}\n")
    text += "footprints:\n" if imports else ""
    for file, features in imports:
        _write_geojson(tmp_path / file, features)
        text += f"  - {{file: {file}, coordinates: local}}\n"
    path = tmp_path / "scene.yaml"
    path.write_text(text + extra)
    return str(path)


def _doctored(rec, scenario: str) -> dict:
    """The honest plan, its record listing every PV of ``scenario`` as the loader names them."""
    bad = copy.deepcopy(rec)
    bad["prohibited_volumes"] = [pv.to_record() for pv in load_scenario(scenario).pvs]
    return bad


def _verify(tmp_path, record, scenario) -> tuple[int, dict]:
    path = tmp_path / "result.json"
    path.write_text(json.dumps(record))
    res = CliRunner().invoke(app, ["verify", str(path), "--scenario", scenario, "--json"])
    return res.exit_code, json.loads(res.stdout)


FAR = 6000.0
"""Where the namesake stands (m, east and north of the start): far from every node."""

CASES = {
    "a PV and an import both named tower": lambda p: (
        "tower", [("sheds.geojson", [_feature(FAR, FAR, 10.0, name="tower")])]),
    "two imports each holding a hall": lambda p: (
        False, [("a.geojson", [_feature(p[0], p[1], p[2] + 30.0, half=40.0, name="hall")]),
                ("b.geojson", [_feature(FAR, FAR, 10.0, name="hall")])]),
    # the box is PV 1, so box-1; so is box.geojson's feature 1 (no name, no id)
    "an unnamed box and an unnamed, id-less feature of box.geojson": lambda p: (
        None, [("box.geojson", [_feature(FAR, -FAR, 10.0, name="shed"),
                                _feature(FAR, FAR, 10.0)])]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_namesake_never_hides_a_pv_on_the_path(solved, tmp_path, case):
    _, sol, rec = solved("hemisphere")
    scenario = _scene(tmp_path, sol.x[NODE, :3], *CASES[case](sol.x[NODE, :3]))
    bad = _doctored(rec, scenario)
    names = [pv["name"] for pv in bad["prohibited_volumes"]]
    assert len(set(names)) == len(names) >= 3  # the loader's names are unique
    code, out = _verify(tmp_path, bad, scenario)
    cert = out["certificate"]
    assert code == 1 and not out["passed"]
    assert cert["scenario"]["passed"]  # the record lists every PV: only the path is wrong
    results = cert["clearance"]["pvs"]
    assert set(results) == set(names)  # every PV kept, as the loader names it
    assert min(v["min_m"] for v in results.values()) < -25.0  # 30 m deep, found


def test_a_namesake_never_hides_a_pv_on_an_episodes_path(tmp_path):
    """The episode version: the trap episode's flown path, a box on it, a far namesake."""
    import avoidopt
    from avoidopt.records.episode import build_episode_record
    from avoidopt.verify import check_episode

    short = "simulation:\n  duration_s: 6.0\n"
    plain = _scene(tmp_path, None, False, [], short)
    ep = build_episode_record(avoidopt.simulate(avoidopt.compile(plain)))
    k = len(ep["flown"]["t"]) // 2
    p = [ep["flown"][a][k] for a in ("xc", "yc", "zc")]
    scenario = _scene(tmp_path, p, "tower",
                      [("sheds.geojson", [_feature(FAR, FAR, 10.0, name="tower")])], short)
    bad = copy.deepcopy(ep)
    bad["prohibited_volumes"] = [pv.to_record() for pv in load_scenario(scenario).pvs]
    cert = check_episode(bad, scenario=scenario)
    assert not cert["passed"] and cert["timing"]["passed"] and cert["dynamics"]["passed"]
    assert set(cert["clearance"]["pvs"]) == {"dome", "tower", "tower-0"}
    assert cert["clearance"]["pvs"]["tower"]["min_m"] < -25.0


def test_a_pv_named_like_a_split_piece_renames_the_building(tmp_path):
    """A PV ``blk/1`` beside a footprint ``blk`` that splits into pieces: no two PVs share
    a name (the building takes its id), and the verifier names them the same way."""
    from avoidopt.verify.regions import regions_of

    ell = [[[0, 0], [40, 0], [40, 10], [10, 10], [10, 40], [0, 40], [0, 0]]]
    feature = {"type": "Feature", "properties": {"height": 30.0, "name": "blk"},
               "geometry": {"type": "Polygon", "coordinates": ell}}
    _write_geojson(tmp_path / "blk.geojson", [feature])
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    text += ("  - {name: blk/1, kind: ball, center_m: [3000, 3000, 100], radius_m: 20}\n"
             "footprints:\n  - {file: blk.geojson, coordinates: local}\n")
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    sc = load_scenario(path)
    names = [pv.name for pv in sc.pvs]
    assert len(set(names)) == len(names) and "blk/1" in names and "blk-0/1" in names
    assert [r.name for r in regions_of(sc)] == names


def test_the_loader_refuses_two_pvs_of_one_name_whatever_made_them(tmp_path, monkeypatch):
    """The last guard: if naming ever let two PVs share a name, the scenario is refused."""
    from avoidopt.scenario import footprints

    monkeypatch.setattr(footprints, "_unique_name", lambda *a, **k: "dome")
    _write_geojson(tmp_path / "b.geojson", [_feature(FAR, FAR, 10.0, name="x")])
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    path = tmp_path / "scene.yaml"
    path.write_text(text + "footprints:\n  - {file: b.geojson, coordinates: local}\n")
    with pytest.raises(ScenarioError, match="two prohibited volumes are named 'dome'"):
        load_scenario(path)


def test_no_result_is_overwritten_when_regions_share_a_name(solved):
    """Regions given by hand with one name: both results kept, the near one fails."""
    from avoidopt.verify.certificate import clearance
    from avoidopt.verify.continuous import aircraft_of, fly
    from avoidopt.verify.parts import NormPart
    from avoidopt.verify.regions import Region

    _, sol, rec = solved("hemisphere")
    p = np.asarray(sol.x[NODE, :3], float)
    box = NormPart(np.inf, np.eye(3) / 30.0)
    near = Region("twin", p, (box,), radius_m=52.0)
    far = Region("twin", p + [FAR, FAR, 0.0], (box,), radius_m=52.0)
    out = clearance([near, far], rec, fly(rec, aircraft_of(rec)), 23.8)
    assert set(out["pvs"]) == {"twin", "twin #2"} and not out["passed"]
