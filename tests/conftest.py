"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=5000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
PAPER_SCENARIOS = ["hemisphere", "hemisphere-cylinder", "polyhedron", "urban"]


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
            cache[name] = (problem, sol, build_record(problem, sol))
        return cache[name]

    return get
