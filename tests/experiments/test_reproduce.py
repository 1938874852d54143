"""The reproduction commands run and put the paper's figures beside ours."""

import json

from typer.testing import CliRunner

from avoidopt.cli import app

runner = CliRunner()


def test_table1_rows():
    res = runner.invoke(app, ["reproduce", "table1", "-k", "1", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)["rows"]
    seen = {(r["initialisation"], r["starting_point"]) for r in rows}
    for phase in ("pretrigger", "posttrigger"):
        for init in ("zero", "reference", "shift", "shift + multipliers"):
            assert (init, phase) in seen
    paper = [r for r in rows if r["paper_solve_s"] is not None]
    assert len(paper) == 6 and all(r["status"] == "optimal" and r["iterations"] > 0
                                   for r in paper)


def test_reproduce_rejects_an_unknown_target():
    res = runner.invoke(app, ["reproduce", "table2"])
    assert res.exit_code == 2 and "table1, fig12 or fig12-map" in res.output
