"""Initial guesses are types; the scenario's spellings map onto them."""

import pytest

import avoidopt
from avoidopt.errors import ScenarioError
from avoidopt.guess import Escape, FromRecord, Reference, Separating, Shift, Turn, Warm, Zero
from avoidopt.records.guess import as_guess


def test_names_map_to_types():
    assert as_guess("reference") == Reference() and as_guess("zero") == Zero()
    assert as_guess("separating") == Separating() and as_guess("escape") == Escape()
    assert as_guess("turn:-1") == Turn(-1) and as_guess("turn:1").label == "turn:1"
    with pytest.raises(ValueError, match="side"):
        Turn(2)
    with pytest.raises(ScenarioError, match="cannot read result"):
        as_guess("no-such-file.json")
    # a misspelt name lists the names (it said "no such file 'turn:2'")
    with pytest.raises(ScenarioError, match=r"unknown guess 'turn:2': one of reference, "):
        as_guess("turn:2")


def test_every_guess_type_solves_and_labels_itself():
    problem = avoidopt.compile("hemisphere")
    first = problem.solve(init=Zero())
    assert first.init == "zero" and first.is_feasible
    assert problem.solve(init=Turn(1)).init == "turn:1"
    separating = problem.solve(init=Separating())
    assert separating.init == "separating" and separating.is_feasible
    assert separating.objective == pytest.approx(first.objective, rel=1e-5)
    escape = problem.solve(init="escape")
    assert escape.init.startswith("escape:") and escape.is_feasible
    assert escape.objective == pytest.approx(first.objective, rel=1e-5)
    assert problem.solve(init=Warm(first)).init == "solution"
    shifted = problem.solve(x0=first.x[3], u0=first.u[3], init=Shift(first, 1.2))
    assert shifted.init == "shift:3" and shifted.is_feasible
    record = FromRecord(first.x, first.u, first.u_f, "mine")
    assert problem.solve(init=record).init == "result:mine"
    short = FromRecord(first.x[:10], first.u[:9], first.u_f, "short")
    with pytest.raises(ScenarioError, match="has 10 nodes"):
        problem.initialise(short)


def test_the_schema_accepts_exactly_the_named_guesses():
    from avoidopt.records.guess import NAMED
    from avoidopt.scenario.fields import INIT_NAMES

    assert set(NAMED) == set(INIT_NAMES)


def test_escape_guess_starts_at_the_escape_flown_and_outside_every_pv():
    import numpy as np

    from avoidopt.control.backstop import best_escape

    problem = avoidopt.compile("four-cylinders-trap")
    x, u, u_f, name = best_escape(problem)
    label = problem.initialise("escape")
    assert label == f"escape:{name}"
    m = problem.model
    start = np.array([[m.x[i, s].value for s in ("xc", "yc", "zc", "gamma", "chi", "V")]
                      for i in m.I])
    assert np.array_equal(start, x)
    # the escape clears, so its separating duals keep every node row (at half scale, the
    # rows' separation is half the gauge's: positive where the gauge exceeds 2)
    assert all(pv.gauge(x[:, :3]).min() > 1.0 for pv in problem.data.pvs)
