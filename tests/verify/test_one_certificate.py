"""One certificate (issue 52): the solve's and ``verify --scenario``'s agree, and a bound
that falls short of the clearance is never a verdict.

The scene is the issue's kind: tall, thin boxes (200 m footprints, 950-1,370 m tall, the
cells of a ridge up to 3,800 m) beside and below a B767 that climbs over them at 3,600 m,
its plan ending in a steady climb whose terminal ray passes over the cells.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import avoidopt.verify.certificate as certificate
from avoidopt.cli import app
from avoidopt.verify import certify
from avoidopt.verify.distance import Distances
from tests.conftest import ROOT


def _ridge(nx: int = 12, ny: int = 6) -> dict:
    """The ridge: ``nx`` x ``ny`` cells 200 m wide, tops on a crest 2.6 km ahead."""
    pvs = []
    for i in range(nx):
        for j in range(ny):
            x, y = 1200.0 + 200.0 * i, -500.0 + 200.0 * j
            top = 3000.0 + 800.0 * float(np.exp(-((x - 2600.0) / 900.0) ** 2))
            h = 950.0 + 420.0 * ((i * 7 + j * 3) % 11) / 10.0
            pvs.append({"name": f"cell-{i}-{j}", "kind": "box",
                        "center_m": [x, y, top - h / 2.0], "size_m": [200.0, 200.0, h]})
    return {"name": "ridge", "aircraft": "b767-300",
            "initial_state": {"xc_m": 0.0, "yc_m": 0.0, "zc_m": 3600.0, "gamma_deg": 0.0,
                              "chi_deg": 0.0, "V_mps": 130.0},
            "initial_input": {"mu_deg": 0.0}, "prohibited_volumes": pvs}


@pytest.fixture(scope="module")
def ridge(tmp_path_factory):
    """The ridge solved by ``avoidopt solve``: (scenario path, the record it wrote)."""
    folder = tmp_path_factory.mktemp("ridge")
    path = folder / "ridge.yaml"
    path.write_text(yaml.safe_dump(_ridge()))
    res = CliRunner().invoke(app, ["solve", str(path), "-o", str(folder / "out")])
    assert res.exit_code == 0, res.output
    return path, json.loads((folder / "out" / "result.json").read_text())


def _same(a: dict, b: dict) -> None:
    """Two certificates' clearances agree: verdicts, PVs, and every distance both measured."""
    ca, cb = a["clearance"], b["clearance"]
    assert a["passed"] == b["passed"] and ca["passed"] == cb["passed"]
    summed = (a.get("summarised") or {}).get("clearance")
    if summed:  # a dense scene's record lists the PVs near the plan, ``b`` every PV
        others = [v["min_m"] for n, v in cb["pvs"].items() if n not in ca["pvs"]]
        assert set(ca["pvs"]) < set(cb["pvs"]) and len(others) == summed["count"]
        assert min(others) == pytest.approx(summed["min_m"], abs=1e-3)
    else:
        assert set(ca["pvs"]) == set(cb["pvs"])
    both = [n for n in ca["pvs"] if ca["pvs"][n]["exact"] and cb["pvs"][n]["exact"]]
    for n in both:
        assert ca["pvs"][n]["min_m"] == pytest.approx(cb["pvs"][n]["min_m"], abs=1e-3), n
    assert ca["achieved_m"] == pytest.approx(cb["achieved_m"], abs=1e-3)


def test_the_ridge_solves_certifies_and_verifies_the_same_way(ridge, tmp_path):
    path, rec = ridge
    assert rec["status"] == "optimal" and rec["certificate"]["passed"]
    assert rec["trajectory"]["gamma"][-1] > np.radians(1.0)  # a climbing terminal ray
    assert rec["trajectory"]["zc"][-1] > 3700.0  # climbed over the crest's cells
    (tmp_path / "result.json").write_text(json.dumps(rec))
    res = CliRunner().invoke(app, ["verify", str(tmp_path / "result.json"), "--scenario",
                                   str(path), "--json"])
    assert res.exit_code == 0, res.output
    _same(rec["certificate"], json.loads(res.stdout)["certificate"])


def _failing_conic(region, a, e, half_line=False):
    """cvxpy's answer when its solver fails: no distance."""
    n = len(np.atleast_2d(a))
    return Distances(np.full(n, np.nan), np.zeros(n), False)


def test_with_every_conic_program_failing_the_closed_forms_give_the_same_verdict(
        ridge, monkeypatch):
    """Before, a failed chord program fell back on the separating faces' bound: 392 m
    "inside" a cell the plan passes 48 m over, and the honest plan failed."""
    path, rec = ridge
    record = {k: v for k, v in rec.items() if k != "certificate"}
    conic = certify(record)
    monkeypatch.setattr(certificate, "distances", _failing_conic)
    for cert in (certify(record), certify(record, scenario=str(path))):
        assert cert["passed"], cert["clearance"]["achieved_m"]
        pvs = cert["clearance"]["pvs"]
        for name, v in conic["clearance"]["pvs"].items():
            # measured there: measured here, or a bound that proves the clearance
            method, chords = pvs[name]["chord_method"], pvs[name]["chords_m"]
            assert method == "closed form" or (
                method == "bound" and chords > cert["clearance"]["margin_m"]
                + certificate.EXACT_WITHIN_M), (name, method, chords)
            if v["exact"] and pvs[name]["exact"]:
                assert pvs[name]["min_m"] <= v["min_m"] + 1e-4  # a lower bound ...
                assert pvs[name]["min_m"] == pytest.approx(v["min_m"], abs=3e-3)  # ... tight
        assert cert["clearance"]["achieved_m"] == pytest.approx(
            conic["clearance"]["achieved_m"], abs=3e-3)


def test_a_plan_through_a_cell_fails_both_ways_with_every_conic_failing(ridge, monkeypatch):
    path, rec = ridge
    bad = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    cell = next(pv for pv in bad["prohibited_volumes"] if pv["name"] == "cell-7-2")
    for axis, value in zip(("xc", "yc", "zc"), cell["center"], strict=True):
        bad["trajectory"][axis][30] = float(value)
    monkeypatch.setattr(certificate, "distances", _failing_conic)
    for cert in (certify(bad), certify(bad, scenario=str(path))):
        assert not cert["passed"]
        assert cert["clearance"]["pvs"]["cell-7-2"]["min_m"] < -90.0  # 100 m deep inside


SHIPPED = ["hemisphere", "hemisphere-cylinder", "polyhedron", "four-cylinders-trap", "urban",
           "city-block", "intruder", "hostile-pilot", "buea-campus"]
"""Every shipped scenario but the Manhattan district (a 24 s solve; agreed when measured)."""


@pytest.mark.parametrize("name", SHIPPED)
def test_solve_and_verify_agree_on_every_shipped_scenario(solved, name):
    """The honest plan: both certificates pass, with the same distances. A node moved into
    the nearest PV: both fail."""
    _, _, rec = solved(name)
    path = str(ROOT / "scenarios" / f"{name}.yaml")
    own = rec["certificate"]
    _same(own, certify(rec, scenario=path))
    assert own["passed"]
    nearest = min(own["clearance"]["pvs"], key=lambda n: own["clearance"]["pvs"][n]["min_m"])
    pv = next(p for p in rec["prohibited_volumes"] if p["name"] == nearest)
    bad = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    k = len(bad["trajectory"]["t"]) // 2
    t = float(bad.get("t0_s", 0.0)) + bad["trajectory"]["t"][k]
    inside = np.asarray(pv["center"], float) + t * np.asarray(pv.get("velocity", [0, 0, 0]))
    for axis, value in zip(("xc", "yc", "zc"), inside, strict=True):
        bad["trajectory"][axis][k] = float(value)
    mine, theirs = certify(bad), certify(bad, scenario=path)
    assert not mine["passed"] and not theirs["passed"]
    assert not mine["clearance"]["passed"] and not theirs["clearance"]["passed"]
