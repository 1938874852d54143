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


# ---- faults of the background build (issue 48) ----

def _slow_cc(tmp_path, seconds: float) -> str:
    """A compiler that waits, writes its pid, then is gcc: a build that is running."""
    cc = tmp_path / "slow-cc"
    cc.write_text(f"#!/bin/sh\necho $$ > {tmp_path / 'cc.pid'}\nsleep {seconds}\n"
                  'exec gcc "$@"\n')
    cc.chmod(0o755)
    return str(cc)


def _entry_with_nlp(cache_dir):
    problem = avoidopt.compile(_short(codegen=False))
    (entry,) = cache_dir.iterdir()
    return problem.nlp, entry


@needs_gcc
def test_a_builder_that_died_holds_nothing_up_and_its_leftovers_go(cache_dir, tmp_path,
                                                                    monkeypatch):
    """The builder SIGKILLed mid-build, its compiler too: the marker stays, but no process
    holds its lock, so the next compile builds at once (before: 600 s of waiting on a
    builder nobody runs) and removes the dead one's sources."""
    import os
    import signal

    from avoidopt.nlp import codegen

    nlp, entry = _entry_with_nlp(cache_dir)
    monkeypatch.setenv("CC", _slow_cc(tmp_path, 60))
    assert codegen.start_build(nlp, entry)
    deadline = time.monotonic() + 20
    while not (tmp_path / "cc.pid").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert codegen.building(entry)
    assert not codegen.start_build(nlp, entry)  # one builder per library
    host, pid = (entry / codegen.MARKER).read_text().split()
    assert int(pid) != os.getpid()  # the marker names the builder
    os.killpg(int(pid), signal.SIGKILL)  # the builder's session ...
    os.killpg(int((tmp_path / "cc.pid").read_text()), signal.SIGKILL)  # ... and gcc's
    deadline = time.monotonic() + 10
    while codegen.building(entry) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert (entry / codegen.MARKER).exists() and list(entry.glob(".build-*"))  # left behind
    assert not codegen.building(entry)
    monkeypatch.delenv("CC")
    assert codegen.start_build(nlp, entry)  # taken over at once
    deadline = time.monotonic() + 120
    while codegen.building(entry) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert (entry / cache.LIBRARY).is_file() and not list(entry.glob(".build-*"))


def test_a_marker_whose_process_died_is_taken_over(cache_dir):
    """SIGTERM to a solve the moment its marker appears: a marker nobody holds."""
    import subprocess
    import sys

    from avoidopt.nlp import codegen

    nlp, entry = _entry_with_nlp(cache_dir)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; "
                               f"open({str(entry / codegen.MARKER)!r}, 'w'); "
                               "print('ready', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "ready"
    holder.kill()
    holder.wait()
    assert (entry / codegen.MARKER).exists() and not codegen.building(entry)
    if shutil.which("gcc") is not None:
        assert codegen.start_build(nlp, entry)


@needs_gcc
def test_an_interrupted_build_leaves_nothing_the_next_run_keeps(cache_dir):
    """Ctrl-C during a codegen: true build left tmp*/avoidopt_nlp.c in the entry."""
    _, entry = _entry_with_nlp(cache_dir)
    left = entry / "tmpk2x9w1"
    left.mkdir()
    (left / "avoidopt_nlp.c").write_text("/* 450 KB of C */")
    assert avoidopt.compile(_short(codegen=True)).nlp.backend == "c"
    assert not left.exists() and not list(entry.glob("tmp*"))


@needs_gcc
def test_a_build_past_its_time_is_stopped_with_its_compiler(cache_dir, tmp_path, monkeypatch):
    """gcc held to BUILD_TIMEOUT_S: the solve goes on on the virtual machine at once."""
    import os

    from avoidopt.nlp import _build

    monkeypatch.setattr(_build, "BUILD_TIMEOUT_S", 1.0)
    monkeypatch.setenv("CC", _slow_cc(tmp_path, 60))
    start = time.monotonic()
    problem = avoidopt.compile(_short(codegen=True))
    assert time.monotonic() - start < 20 and problem.nlp.backend == "sx"
    pid = int((tmp_path / "cc.pid").read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # the compiler is gone too
    assert problem.solve().status == "optimal"
