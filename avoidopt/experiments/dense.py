"""The dense scaling table: cities at a fixed density of buildings along the track.

Each case is the ``hemisphere`` scene with a grid of 40-80 m box buildings 130 m apart
about the track (clear of the dome), 10 to 10,000 of them; the aircraft passes over at
150 m. Every building within a few kilometres is in reach, so the active set
(:mod:`avoidopt.ocp.active`) decides what the model holds. Each case runs in a process of
its own, so its peak memory is its own. Also: the Buea campus as shipped and flown over
at 60 m without the altitude floor (every prism in reach).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import resource
import statistics
import time
from typing import Any

import numpy as np
import yaml

from avoidopt._resources import builtin_scenario
from avoidopt.scenario.generate import city_grid

SIZES = (10, 100, 1000, 10000)
"""Buildings in each city."""
SPACING_M = 130.0
"""Distance between neighbouring buildings (m): the density, the same for every size."""
DISTRICTS = ("manhattan-midtown",)
"""Shipped scenarios of real districts, for the ``district`` table (:func:`district_report`)."""


def _city(n: int) -> dict[str, Any]:
    """``hemisphere`` with ``n`` buildings on a square grid centred on the track's start."""
    base = yaml.safe_load(builtin_scenario("hemisphere").read_text(encoding="utf-8"))
    side = int(n ** 0.5) + 2  # a few more than n, some give way to the dome
    rows = side
    grid = city_grid(side, rows, spacing_m=SPACING_M, height_m=(40.0, 80.0), seed=n,
                     origin_m=(-SPACING_M * (side // 4), -SPACING_M * (rows // 2)))
    dome = base["prohibited_volumes"][0]
    cx, cy, _ = dome["center_m"]
    clear = dome["radius_m"] + 60.0
    grid = [b for b in grid
            if (b["center_m"][0] - cx) ** 2 + (b["center_m"][1] - cy) ** 2 > clear ** 2][:n]
    return {**base, "name": f"city-{n}", "prohibited_volumes": [dome, *grid]}




def case(label: str, repeat: int) -> dict[str, Any]:
    """One row, measured in this process (call it in a fresh one for its peak memory)."""
    from avoidopt.problem import AvoidanceProblem
    from avoidopt.records import build_record
    from avoidopt.scenario import load_scenario, scenario_with, validate_scenario

    t = time.perf_counter()
    if label.startswith("city-"):
        scenario = validate_scenario(_city(int(label.split("-")[1])), f"<{label}>")
    elif label in DISTRICTS:
        scenario = load_scenario(label)
    else:
        scenario = load_scenario("buea-campus")
        if label != "buea-campus":  # flown over at 60 m, no altitude floor
            scenario = scenario_with(scenario, {"name": label, "bounds": {"z_min_m": 0.0},
                                                "initial_state": {"zc_m": 60.0}})
    load_s = time.perf_counter() - t
    t = time.perf_counter()
    problem = AvoidanceProblem(scenario)
    sol = problem.solve()
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    # the record's own certificate, on every PV (a dense record, summarised after, would
    # not pass on its own: :mod:`avoidopt.records.summary`)
    cert = build_record(sol)["certificate"]
    cert_s = time.perf_counter() - t
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        again = problem.solve()
        walls.append(time.perf_counter() - t)
    reach = problem.culling
    in_reach = len(reach.kept) + len(reach.outside_corridor)
    return {"case": label, "pvs": len(scenario.pvs), "in_reach": in_reach,
            "in_model": len(problem.data.pvs), "rounds": len(sol.culling.rounds),
            "variables": problem.nlp.n, "status": sol.status, "certified": cert["passed"],
            "iterations": sol.iterations, "load_s": load_s, "first_solve_s": first_s,
            "certificate_s": cert_s, "resolve_s": statistics.median(walls),
            "resolve_iterations": again.iterations,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def dense_report(repeat: int = 3) -> list[dict[str, Any]]:
    """The dense table: one fresh process per row (first solve with its compile)."""
    labels = [f"city-{n}" for n in SIZES] + ["buea-campus", "buea-60m-no-floor"]
    return [_fresh(case, label, repeat) for label in labels]


def _fresh(fn: Any, *args: Any) -> Any:
    """``fn(*args)`` in a fresh process (its imports, compiles and peak memory its own)."""
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def scenario_episode(name: str) -> dict[str, Any]:
    """A shipped scenario's episode with its own settings: late cycles and cycle wall times."""
    from avoidopt.control import simulate
    from avoidopt.problem import AvoidanceProblem
    from avoidopt.scenario import for_episode, load_scenario

    t = time.perf_counter()
    ep = simulate(AvoidanceProblem(for_episode(load_scenario(name))))
    wall = [c.wall_s for c in ep.cycles]
    return {"episode_cycles": len(ep.cycles), "episode_late": sum(c.late for c in ep.cycles),
            "cycle_s_p50": float(np.percentile(wall, 50)),
            "cycle_s_p95": float(np.percentile(wall, 95)), "cycle_s_max": max(wall),
            "episode_s": time.perf_counter() - t,
            "episode_min_m": ep.clearance.get("min_m") if isinstance(ep.clearance, dict)
            else None}


def district_report(repeat: int = 3) -> list[dict[str, Any]]:
    """The district table (issue 45): each real district's solve, re-solve and episode.

    The solve row as :func:`case` (a fresh process: load, first solve with its compiles,
    certificate, ``repeat`` re-solves); the episode with the scenario's own simulation
    settings in another fresh process.
    """
    return [{**_fresh(case, name, repeat), **_fresh(scenario_episode, name)}
            for name in DISTRICTS]


def city_episode(n: int, z_m: float, duration_s: float, deadline: str = "wall"
                 ) -> dict[str, Any]:
    """A receding-horizon episode level through the city of ``n`` buildings at ``z_m`` (m).

    Wings level (mu 0), default simulation settings otherwise (``deadline`` ``wall``: 1.2 s
    of wall time a cycle; ``iterations`` for a run that repeats on any machine): low
    enough and the active set changes along the track. Returns the late cycles, the solve
    and cycle wall times, and how often the model was rebuilt and how often a new set only
    took slots (``docs/2026-12-22-slots.md``).
    """
    from avoidopt.control import simulate
    from avoidopt.problem import AvoidanceProblem
    from avoidopt.scenario import validate_scenario

    raw = _city(n)
    raw["initial_state"] = {**raw["initial_state"], "zc_m": float(z_m)}
    raw["initial_input"] = {"mu_deg": 0.0}
    raw["simulation"] = {"duration_s": float(duration_s), "cycle_s": 1.2, "deadline": deadline}
    problem = AvoidanceProblem(validate_scenario(raw, f"<city-{n} at {z_m} m>"))
    built = problem.changes["rebuilds"]
    ep = simulate(problem)
    solve = [c.solve_s for c in ep.cycles]
    wall = [c.wall_s for c in ep.cycles]
    return {"case": f"city-{n} at {z_m:g} m, {duration_s:g} s", "cycles": len(ep.cycles),
            "late": sum(c.late for c in ep.cycles), "triggers": len(ep.triggers),
            "solve_s_p95": float(np.percentile(solve, 95)), "solve_s_max": max(solve),
            "cycle_s_p95": float(np.percentile(wall, 95)), "cycle_s_max": max(wall),
            "slots": None if problem.slots is None else len(problem.slots.held),
            "rebuilds": problem.changes["rebuilds"] - built,
            "placements": problem.changes["placements"]}
