"""Initial guesses are types; the scenario's spellings map onto them."""

import pytest

import avoidopt
from avoidopt.errors import ScenarioError
from avoidopt.guess import FromRecord, Reference, Separating, Shift, Turn, Warm, Zero
from avoidopt.records.guess import as_guess


def test_names_map_to_types():
    assert as_guess("reference") == Reference() and as_guess("zero") == Zero()
    assert as_guess("separating") == Separating()
    assert as_guess("turn:-1") == Turn(-1) and as_guess("turn:1").label == "turn:1"
    with pytest.raises(ValueError, match="side"):
        Turn(2)
    with pytest.raises(ScenarioError, match="cannot read result"):
        as_guess("no-such-file.json")


def test_every_guess_type_solves_and_labels_itself():
    problem = avoidopt.compile("hemisphere")
    first = problem.solve(init=Zero())
    assert first.init == "zero" and first.is_feasible
    assert problem.solve(init=Turn(1)).init == "turn:1"
    separating = problem.solve(init=Separating())
    assert separating.init == "separating" and separating.is_feasible
    assert separating.objective == pytest.approx(first.objective, rel=1e-5)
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
