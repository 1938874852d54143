"""The C front end: Ipopt's C interface served by the generated library, same iterates."""

import shutil

import numpy as np
import pytest

import avoidopt
from avoidopt.errors import InputError
from avoidopt.guess import Shift
from avoidopt.nlp import native
from avoidopt.scenario import load_scenario, scenario_with

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("native") / "nlp"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("AVOIDOPT_CACHE_DIR", str(folder))
        yield folder


def _short(name="hemisphere", **solver):
    # a short horizon keeps gcc's part short
    return scenario_with(load_scenario(name), {"horizon": {"N": 10, "tf_s": 20.0},
                                               "solver": {"codegen": True, **solver}})


@pytest.fixture(scope="module")
def pair(cache_dir):
    """The same short trap, compiled twice: through cyipopt and through the C front end."""
    return (avoidopt.compile(_short("four-cylinders-trap", frontend="cyipopt")),
            avoidopt.compile(_short("four-cylinders-trap", frontend="c")))


def test_requested_front_end(monkeypatch):
    monkeypatch.delenv(native.ENV, raising=False)
    assert native.requested(None) == "cyipopt"
    monkeypatch.setenv(native.ENV, "c")
    assert (native.requested(None), native.requested("cyipopt")) == ("c", "cyipopt")
    monkeypatch.setenv(native.ENV, "bogus")
    assert native.requested(None) == "cyipopt"


@needs_gcc
def test_same_iterates_bit_for_bit_and_recorded(pair):
    via_cyipopt, via_c = pair
    assert native.unavailable(via_c.nlp) == ""
    a, b = via_cyipopt.solve(), via_c.solve()
    assert (a.frontend, b.frontend) == ("cyipopt", "c")
    assert a.status == b.status == "optimal"
    assert a.iterations == b.iterations > 5
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    assert np.array_equal(a.ipopt.mult_g, b.ipopt.mult_g)
    assert a.ipopt.message == b.ipopt.message
    assert b.ipopt.callback_calls["hess"] == b.iterations  # counted by the glue
    assert 0.0 < b.ipopt.callback_s < b.ipopt.solve_s
    from avoidopt.records import build_record

    assert build_record(b)["frontend"] == "c"


@needs_gcc
def test_warm_started_shift_gives_the_same_iterates(pair):
    out = []
    for problem in pair:
        first = problem.solve()
        x1 = first.x[2]
        problem.set_state(x1, first.u[1], t0_s=first.t_s[2])
        out.append(problem.solve(init=Shift(first, first.t_s[2], duals=True)))
    a, b = out
    assert a.init == b.init and "shift" in a.init
    assert a.iterations == b.iterations
    assert np.array_equal(a.x, b.x)


@needs_gcc
def test_time_limit_and_rejected_options(pair):
    _, via_c = pair
    limited = via_c.solve(options={"max_iter": 2})
    assert limited.frontend == "c" and limited.termination == "iteration_limit"
    assert limited.iterations == 2
    with pytest.raises(InputError, match="no_such_option"):
        via_c.solve(options={"no_such_option": 1.0})
    with pytest.raises(InputError, match="mu_strategy"):
        via_c.solve(options={"mu_strategy": "bogus"})
    assert via_c.solve().status == "optimal"  # nothing left behind


def test_without_a_c_library_cyipopt_solves(monkeypatch):
    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", "off")
    problem = avoidopt.compile(scenario_with(load_scenario("hemisphere"), {
        "horizon": {"N": 10, "tf_s": 20.0}, "solver": {"codegen": False, "frontend": "c"}}))
    assert native.unavailable(problem.nlp) == "the NLP has no C library yet"
    sol = problem.solve()
    assert sol.frontend == "cyipopt" and sol.status == "optimal"


BUNDLED = """
import json, sys
import numpy as np
import avoidopt
from avoidopt.nlp import library, native
from avoidopt.scenario import load_scenario, scenario_with
sc = scenario_with(load_scenario("hemisphere"), {"horizon": {"N": 10, "tf_s": 20.0},
                                                 "solver": {"codegen": True}})
problem = avoidopt.compile(sc)
a = problem.solve()
problem.frontend = "c"
b = problem.solve()
print(json.dumps({"build": library.build().name, "path": str(native._ipopt_path()),
                  "frontends": [a.frontend, b.frontend], "it": [a.iterations, b.iterations],
                  "same": bool(np.array_equal(a.x, b.x))}))
"""


@needs_gcc
def test_the_bundled_ipopt_serves_the_c_front_end_too(cache_dir):
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "AVOIDOPT_IPOPT": "bundled", "AVOIDOPT_CACHE_DIR": str(cache_dir)}
    done = subprocess.run([sys.executable, "-c", BUNDLED], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = json.loads(done.stdout.strip().splitlines()[-1])
    assert run["build"] == "bundled" and "cyipopt_wheels" in run["path"]
    assert run["frontends"] == ["cyipopt", "c"]
    assert run["it"][0] == run["it"][1] and run["same"]


@needs_gcc
def test_arrays_of_the_wrong_size_are_refused_before_ipopt_reads_them(pair):
    _, via_c = pair
    nlp = via_c.nlp
    p = nlp.param_values()
    bounds = (*nlp.variable_bounds(), *nlp.constraint_bounds(p))
    x0 = np.zeros(nlp.n)
    with pytest.raises(ValueError, match="mult_g has shape"):
        native.solve(nlp, p, x0, bounds, {}, False, {"mult_g": np.zeros(nlp.m - 1)})
    with pytest.raises(ValueError, match="x0 has shape"):
        native.solve(nlp, p, x0[:-1], bounds, {}, False, {})


@needs_gcc
def test_an_integer_for_a_real_option_is_taken_quietly(pair, capfd, monkeypatch):
    from avoidopt.nlp import library

    monkeypatch.setattr(library, "_OPTION_KIND", {})  # as in a fresh process
    monkeypatch.setattr(library, "_TAKEN", set())
    for problem in pair:  # cyipopt, then C
        for _ in range(2):
            sol = problem.solve(options={"bound_push": 1, "max_iter": 300})
            assert sol.status == "optimal"
    out = capfd.readouterr()
    assert "Tried to set Option" not in out.out + out.err  # Ipopt's type paragraph
    kinds = library._OPTION_KIND  # learnt from Ipopt, the defaults' integers among them
    assert kinds["bound_push"] == "num" and kinds["max_iter"] == kinds["print_level"] == "int"
    with pytest.raises(InputError, match="no_such_option"):  # a bad name: still refused
        pair[0].solve(options={"no_such_option": 1})


@needs_gcc
@pytest.mark.parametrize("options, reason", [
    ({"tol": -5}, "tol=-5: invalid value; valid: 0 < tol <= +inf"),
    ({"bound_push": -1}, "bound_push=-1: invalid value; valid: 0 < bound_push <= +inf"),
    ({"max_iter": "many"}, "max_iter='many': expects an integer; valid: 0 <= max_iter"),
    ({"mu_strategy": "bogus"}, "mu_strategy='bogus': invalid value; one of monotone, adaptive"),
    ({"mu_strategy": 3}, "mu_strategy=3: expects text; one of monotone, adaptive"),
    ({"no_such_option": 1.0}, "no_such_option=1.0: no such option"),
])
def test_a_refused_option_is_one_line_on_both_front_ends(pair, capfd, options, reason):
    """Ipopt's paragraph about a refused option never reaches the output; its gist is in
    the error, the same through cyipopt and through C."""
    capfd.readouterr()
    for problem in pair:
        with pytest.raises(InputError) as err:
            problem.solve(options=options)
        assert reason in str(err.value)
        assert len(str(err.value).splitlines()) == 1
    out = capfd.readouterr()
    assert "Option" not in out.out + out.err and "###" not in out.out + out.err
