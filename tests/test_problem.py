"""The compile-once problem object: initialisation from a previous result."""

import json

import pytest

import avoidopt
from avoidopt.errors import ScenarioError
from avoidopt.records import build_record, write_result


def test_initialise_from_a_previous_result(tmp_path):
    problem = avoidopt.compile("hemisphere")
    first = problem.solve()
    write_result(build_record(problem, first), tmp_path)
    again = problem.solve(init=str(tmp_path / "result.json"))
    assert again.status == "optimal"
    assert again.init.startswith("result:")
    assert again.objective == pytest.approx(first.objective, rel=1e-5)
    assert again.iterations < first.iterations


def test_initialise_from_a_bad_record(tmp_path):
    problem = avoidopt.compile("hemisphere")
    (tmp_path / "r.json").write_text(json.dumps({"trajectory": {}}))
    with pytest.raises(ScenarioError, match="not a result record"):
        problem.solve(init=str(tmp_path / "r.json"))
