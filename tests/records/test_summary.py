"""Records of dense scenes: the PVs near the plan in full, the rest summarised (issue 45).

The summary must never let a record pass for more than it holds: alone, such a record does
not pass ``verify``; with its scenario, every PV is checked again, and the names the record
leaves out must be exactly the ones it summarises.
"""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import avoidopt
from avoidopt.cli import app
from avoidopt.records import build_record
from avoidopt.records.summary import FULL_PVS, NEAR_M
from avoidopt.scenario.generate import city_grid
from avoidopt.verify import certify
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    """600 buildings of 40-80 m under a pass at 150 m, beside the hemisphere's dome."""
    base = yaml.safe_load((ROOT / "scenarios" / "hemisphere.yaml").read_text())
    town = city_grid(30, 20, spacing_m=130.0, origin_m=(-1500.0, -1300.0),
                     height_m=(40.0, 80.0))
    base["prohibited_volumes"] += town
    base["name"] = "dense"
    path = tmp_path_factory.mktemp("dense") / "dense.yaml"
    path.write_text(yaml.safe_dump(base, sort_keys=False))
    sol = avoidopt.compile(path).solve()
    assert sol.status == "optimal"
    return path, sol, build_record(sol)


def _verify(record, tmp_path, *args):
    f = tmp_path / "result.json"
    f.write_text(json.dumps(record))
    res = CliRunner().invoke(app, ["verify", str(f), "--json", *args])
    return res.exit_code, json.loads(res.output)["certificate"]


def test_a_dense_record_lists_the_pvs_near_the_plan_and_sums_up_the_rest(dense):
    path, sol, rec = dense
    listed = {pv["name"] for pv in rec["prohibited_volumes"]}
    summary = rec["pv_summary"]
    assert len(listed) + summary["count"] == 601 > FULL_PVS
    assert "dome" in listed and summary["count"] > 300
    # none nearer than the clearance plus NEAR_M is left out, by the scenario's own PVs
    # (its distances and the record's, two conic programs, agree to 1e-6 m)
    full = certify(rec, scenario=str(path))
    assert len(full["clearance"]["pvs"]) == 601
    distance = {k: v["min_m"] for k, v in full["clearance"]["pvs"].items()}
    margin = sol.tightening.clearance_m
    assert all(d > margin + NEAR_M for n, d in distance.items() if n not in listed)
    assert summary["closest_m"] == pytest.approx(min(d for n, d in distance.items()
                                                     if n not in listed), abs=1e-6)
    cert = rec["certificate"]
    assert cert["passed"] and set(cert["clearance"]["pvs"]) == listed
    assert cert["summarised"]["clearance"]["count"] == summary["count"]


def test_alone_it_does_not_pass_with_its_scenario_it_does(dense, tmp_path):
    path, _, rec = dense
    code, cert = _verify(rec, tmp_path)
    assert code == 1 and not cert["passed"] and not cert["summary"]["passed"]
    assert "--scenario" in cert["summary"]["reason"]
    code, cert = _verify(rec, tmp_path, "--scenario", str(path))
    assert code == 0 and cert["passed"]
    assert cert["scenario"]["summarised"] == rec["pv_summary"]["count"]
    assert len(cert["clearance"]["pvs"]) == 601  # every PV of the scenario


def test_doctored_summaries_fail(dense, tmp_path):
    path, _, rec = dense
    scenario = ("--scenario", str(path))
    summary = rec["pv_summary"]
    # a listed PV dropped from the record: the unlisted names are no longer the summary's
    dropped = {**rec, "prohibited_volumes": rec["prohibited_volumes"][1:]}
    # the count or the names' hash changed
    doctored = [dropped] + [{**rec, "pv_summary": {**summary, key: value}} for key, value in (
        ("count", summary["count"] + 1), ("count", str(summary["count"])),
        ("names_sha256", "0" * 64))]
    for bad in doctored:
        code, cert = _verify(bad, tmp_path, *scenario)
        assert code == 1 and not cert["summary"]["passed"] and not cert["summary"]["names_match"]
    # not a summary at all: a failed check, not a crash, alone and with the scenario
    for value in ([1], "x", 5, True, None, {}):
        for args in ((), scenario):
            code, cert = _verify({**rec, "pv_summary": value}, tmp_path, *args)
            assert code == 1 and not cert["passed"], (value, args)


def test_a_summary_whose_claims_are_false_fails(dense, tmp_path):
    """Found by review: listing nothing and summarising every PV, the dome 25 m from the
    plan among them, with the right names' hash and closest_m = 1e9, passed."""
    from avoidopt.records.summary import names_sha256

    path, _, rec = dense
    names = [pv["name"] for pv in yaml.safe_load(path.read_text())["prohibited_volumes"]]
    every = {**rec, "prohibited_volumes": [], "pv_summary": {
        **rec["pv_summary"], "count": len(names), "names_sha256": names_sha256(names),
        "closest_m": 1e9}}
    code, cert = _verify(every, tmp_path, "--scenario", str(path))
    assert code == 1 and cert["summary"]["names_match"]
    assert "dome" in cert["summary"]["nearer_than_claimed"]
    assert "closest_m" in cert["summary"]["reason"]


def test_a_summary_deleted_from_the_record_still_fails_alone(dense, tmp_path):
    """The certificate's and the culling's traces of it remain (found by review)."""
    _, _, rec = dense
    code, cert = _verify({k: v for k, v in rec.items() if k != "pv_summary"}, tmp_path)
    assert code == 1 and not cert["summary"]["passed"]


def test_the_table_prints_names_as_they_are(dense, tmp_path):
    """A name that is Rich markup ("[/]") was an internal error, exit 3 (found by review)."""
    _, _, rec = dense
    pvs = [{**rec["prohibited_volumes"][0], "name": "[/]"}, *rec["prohibited_volumes"][1:]]
    f = tmp_path / "markup.json"
    f.write_text(json.dumps({**rec, "prohibited_volumes": pvs,
                             "pv_summary": {**rec["pv_summary"], "count": "[/]"}}))
    res = CliRunner().invoke(app, ["verify", str(f)])
    assert res.exit_code == 1 and "[/]" in res.output and "internal error" not in res.output


def test_a_plan_moved_into_a_summarised_building_fails(dense, tmp_path):
    """The summary's claims are not trusted: with the scenario, the building is checked."""
    path, _, rec = dense
    listed = {pv["name"] for pv in rec["prohibited_volumes"]}
    town = yaml.safe_load(path.read_text())["prohibited_volumes"]
    far = next(pv for pv in town if pv["name"] not in listed)
    tr = rec["trajectory"]
    doctored = {**rec, "trajectory": {**tr, "xc": list(tr["xc"]), "yc": list(tr["yc"]),
                                      "zc": list(tr["zc"])}}
    k = 20
    for axis, value in zip(("xc", "yc", "zc"), far["center_m"], strict=True):
        doctored["trajectory"][axis][k] = float(value)
    code, cert = _verify(doctored, tmp_path, "--scenario", str(path))
    assert code == 1 and not cert["clearance"]["pvs"][far["name"]]["passed"]
    assert np.isfinite(cert["clearance"]["pvs"][far["name"]]["min_m"])


def test_the_figure_says_which_pvs_it_leaves_out(dense):
    from avoidopt.plot import plot_record

    _, _, rec = dense
    fig = plot_record(rec)
    title = fig._suptitle.get_text()
    assert f"{rec['pv_summary']['count']} more" in title and "not drawn" in title
    assert f"the {len(rec['prohibited_volumes'])} nearest" in title


def test_a_listed_name_holding_a_hash_keeps_its_certificate_entry():
    """OSM names hold " #" ("Tower #3"): its entry was summed up as another's namesake."""
    from avoidopt.records.summary import summarise

    pv = {"min_gauge": 2.0}
    record = {"prohibited_volumes": [{**pv, "name": "Tower #3"}, {**pv, "name": "far"}],
              "certificate": {"clearance": {"pvs": {
                  "Tower #3": {"min_m": 30.0, "passed": True},
                  "Tower #3 #2": {"min_m": 31.0, "passed": True},
                  "far": {"min_m": 900.0, "passed": True}}}}}
    summarise(record, {"Tower #3"})
    assert set(record["certificate"]["clearance"]["pvs"]) == {"Tower #3", "Tower #3 #2"}
    assert record["certificate"]["summarised"]["clearance"]["count"] == 1
    assert record["pv_summary"]["closest_m"] == 900.0
