"""Errors cross process boundaries whole (campaign workers, benchmark processes)."""

import pickle

from avoidopt.errors import AircraftError, InputError, Problem, ScenarioError


def test_an_input_error_pickles_with_its_problems():
    for cls in (InputError, ScenarioError, AircraftError):
        e = cls([Problem("city.yaml", "footprints[0].file", "cannot read", 7)])
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is cls and back.problems == e.problems and str(back) == str(e)
