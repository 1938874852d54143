"""The generated C library: same iterates as the virtual machine, built now or in the
background, found by later compiles."""

import shutil
import time

import numpy as np
import pytest

import avoidopt
from avoidopt.nlp import cache
from avoidopt.nlp.codegen import mode
from avoidopt.scenario import load_scenario, scenario_with

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", str(tmp_path / "c"))
    return tmp_path / "c"


def _short(**solver):
    # a short horizon keeps gcc's part short
    return scenario_with(load_scenario("hemisphere"),
                         {"horizon": {"N": 8, "tf_s": 20.0}, "solver": solver})


def test_mode_explicit_beats_the_environment(monkeypatch):
    monkeypatch.setenv("AVOIDOPT_CODEGEN", "off")
    assert (mode(True), mode(False), mode("auto"), mode(None)) == ("on", "off", "auto", "off")
    monkeypatch.setenv("AVOIDOPT_CODEGEN", "bogus")
    assert mode(None) == "auto"


@needs_gcc
def test_library_gives_the_same_iterates_bit_for_bit(cache_dir):
    vm = avoidopt.compile(_short(codegen=False))
    assert vm.nlp.backend == "sx"
    c = avoidopt.compile(_short(codegen=True))
    assert c.nlp.backend == "c"
    (entry,) = cache_dir.iterdir()
    assert (entry / cache.LIBRARY).is_file()  # joins the same cache entry
    a, b = vm.solve(), c.solve()
    assert (a.backend, b.backend) == ("sx", "c")
    assert a.status == b.status == "optimal" and a.iterations == b.iterations
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    again = avoidopt.compile(_short(codegen=True))
    assert again.nlp.cached and again.nlp.backend == "c"
    assert again.nlp.expressions()["g"].shape == (again.nlp.m, 1)  # SX still reachable
    assert np.array_equal(again.solve().x, a.x)


@needs_gcc
def test_auto_builds_in_the_background_and_switches(cache_dir):
    problem = avoidopt.compile(_short(codegen="auto"))
    assert problem.nlp.backend == "sx"  # ready at once, on the virtual machine
    first = problem.solve()
    (entry,) = cache_dir.iterdir()
    deadline = time.monotonic() + 180
    while (entry / ".building").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert (entry / cache.LIBRARY).is_file()
    assert not list(entry.glob(".build-*"))  # the builder cleaned up
    second = problem.solve()
    assert problem.nlp.backend == "c"
    assert np.array_equal(first.x, second.x) and first.iterations == second.iterations
    later = avoidopt.compile(_short(codegen="auto"))
    assert later.nlp.cached and later.nlp.backend == "c"


def test_auto_without_a_compiler_stays_on_the_virtual_machine(cache_dir, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    problem = avoidopt.compile(_short(codegen="auto"))
    assert problem.nlp.backend == "sx" and problem._library is None
    assert problem.solve().status == "optimal"
    (entry,) = cache_dir.iterdir()
    assert not (entry / ".building").exists() and not (entry / cache.LIBRARY).exists()
