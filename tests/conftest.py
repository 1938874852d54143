"""Shared fixtures."""

from __future__ import annotations

import gc
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=5000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")

# Scenarios that leave solver.codegen unset use CasADi's virtual machine in the tests:
# the C library gives the same iterates bit for bit (tests/nlp/test_codegen.py), and a
# background gcc per new structure would compete with the tests for this machine's two
# cores. Subprocesses (CLI, notebooks) inherit this.
os.environ.setdefault("AVOIDOPT_CODEGEN", "off")

ROOT = Path(__file__).resolve().parents[1]

SLOW = ("test_notebooks.py", "campaign/", "control/", "experiments/", "test_cli.py",
        "verify/test_episode.py", "verify/test_service.py", "aircraft/test_from_openap.py",
        "test_soft.py", "records/test_io.py", "nlp/test_library.py")
"""Test files (under ``tests/``) of end-to-end runs: notebooks, episodes, campaigns, the
command line in subprocesses, every OpenAP type. ``pytest -m "not slow"`` leaves them
out (the quick subset of the README)."""


def pytest_collection_finish(session):
    """Full passes of the cyclic garbage collector less often than by default.

    The session's heap holds every imported module (Pyomo, CasADi, SciPy, cvxpy, pandas:
    over 200,000 objects) and what tests keep, and a full pass walks all of it: over
    tests/ocp and tests/control, 77 full passes took 25 s of 166. With the third
    threshold at 100 (Python's default is 10) 37 took 14 s; the younger generations are
    collected as usual. Freezing the imports instead would leave the episode loop's own
    freeze (``avoidopt.control.loop.settled_heap``) out of the tests.
    """
    gc.set_threshold(700, 10, 100)


def pytest_collection_modifyitems(config, items):
    """Mark the tests of :data:`SLOW` files ``slow``."""
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(ROOT / "tests").as_posix()
        if rel.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
PAPER_SCENARIOS = ["hemisphere", "hemisphere-cylinder", "polyhedron", "urban"]


def independent_gauge(pv: dict, p, t_s=0.0):
    """Gauge of positions ``p`` (n, 3) for a recorded PV at times ``t_s`` (s).

    Written from the record's canonical atoms with numpy only, nothing from avoidopt, so
    that tests check records independently of the code that wrote them.
    """
    t = np.broadcast_to(np.asarray(t_s, float), (np.atleast_2d(p).shape[0],))
    center = np.asarray(pv["center"]) + t[:, None] * np.asarray(pv.get("velocity", [0, 0, 0]))
    d = np.atleast_2d(p) - center
    out = []
    for atom in pv["atoms"]:
        hd = d @ np.asarray(atom["H"]).T
        if atom["norm"] == "halfspace":
            out.append(np.maximum(hd.max(axis=1), 0.0))
        else:
            q = np.inf if atom["norm"] == "inf" else float(atom["norm"])
            out.append(np.linalg.norm(hd, ord=q, axis=1))
    return np.max(out, axis=0)


@pytest.fixture(scope="session")
def solved():
    """Solve each paper scenario once per session: name -> (problem, solution, record)."""
    import avoidopt
    from avoidopt.records import build_record

    cache = {}

    def get(name: str):
        if name not in cache:
            problem = avoidopt.compile(ROOT / "scenarios" / f"{name}.yaml")
            sol = problem.solve()
            cache[name] = (problem, sol, build_record(sol))
        return cache[name]

    return get


def footprint_scenario(tmp_path: Path, features: list[dict], **imp) -> str:
    """A scenario of one footprint import (``imp``: its settings) of ``features``, in
    ``tmp_path`` (``b.geojson`` and ``s.yaml``); its path."""
    import json

    (tmp_path / "b.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                    "features": features}))
    (tmp_path / "s.yaml").write_text(json.dumps({
        "initial_state": {"zc_m": 150, "V_mps": 130},
        "footprints": [{"file": "b.geojson", **imp}]}))
    return str(tmp_path / "s.yaml")
