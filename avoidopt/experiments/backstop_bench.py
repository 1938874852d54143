"""``avoidopt bench --backstop``: what the recovery backstop costs a cycle, by scene size.

Each case flies the scenario's reference (the pilot's input held) for one horizon and, at
every cycle on it, runs the backstop as the loop does: the whole library from the plan's
start and from one cycle on (:meth:`~avoidopt.control.backstop.Backstop.assess`), timed
on the wall clock. Cases: a synthetic city of 100, 1,000 and 5,000 box buildings
(40-160 m tall, 130 m apart, yawed at random) with a track at 100 m into one of their
rows, and the real
district of ``manhattan-midtown`` (5,113 prisms). Reported: p50, p95 and max per cycle,
and how many cycles had an escape that clears.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from avoidopt.scenario.generate import city_grid

CITY_SIZES = (100, 1000, 5000)
"""Buildings of the synthetic cities."""
SPACING_M = 130.0
"""Distance between neighbouring buildings (m)."""


def _city(n: int) -> dict[str, Any]:
    """A B767 level at 100 m heading east at a row of a square grid of ``n`` buildings."""
    side = int(np.ceil(np.sqrt(n)))
    grid = city_grid(side, side, spacing_m=SPACING_M, size_m=(40.0, 40.0),
                     height_m=(40.0, 160.0), origin_m=(600.0, -SPACING_M * (side // 2)),
                     seed=n)[:n]
    return {"name": f"backstop-city-{n}", "aircraft": "b767-300",
            "initial_state": {"xc_m": 0.0, "yc_m": 0.0, "zc_m": 100.0, "gamma_deg": 0.0,
                              "chi_deg": 0.0, "V_mps": 130.0},
            "initial_input": {"mu_deg": 0.0},
            "bounds": {"z_min_m": 60.0, "z_max_m": 130.0, "terminal_z_min_m": 60.0},
            "prohibited_volumes": grid}


def case(label: str, scenario: Any, repeat: int) -> dict[str, Any]:
    """One row: the backstop's wall time per cycle along the reference."""
    from avoidopt.aircraft.simulate import fly
    from avoidopt.control.backstop import Backstop
    from avoidopt.control.loop import settled_heap
    from avoidopt.ocp.data import resolve
    from avoidopt.verify.clearance import Clearance
    from avoidopt.verify.regions import regions_of

    data = resolve(scenario)
    t = time.perf_counter()
    clearance = Clearance(regions_of(scenario))
    index_s = time.perf_counter() - t
    backstop = Backstop(data, clearance)
    cycle = scenario.simulation.cycle_s
    times = np.arange(0.0, data.N * data.dt_s, cycle)
    states = fly(data.aircraft, data.x0, data.u0, float(times[-1] + cycle),
                 np.r_[times, times[-1] + cycle])[1]
    walls, clears = [], 0
    with settled_heap():  # as in an episode: the collector's full passes skip the scene
        for _ in range(repeat):
            for k, t0 in enumerate(times):
                start = time.perf_counter()
                now, _ = backstop.assess([(states[k], data.u0, float(t0)),
                                          (states[k + 1], data.u0, float(t0 + cycle))])
                walls.append(time.perf_counter() - start)
                clears += now.any_clears
    w = 1e3 * np.asarray(walls)
    return {"case": label, "pvs": len(clearance), "escapes": len(backstop.escapes),
            "cycles": len(walls), "index_s": round(index_s, 3),
            "cycle_ms_p50": round(float(np.percentile(w, 50)), 1),
            "cycle_ms_p95": round(float(np.percentile(w, 95)), 1),
            "cycle_ms_max": round(float(w.max()), 1),
            "cycles_with_a_clearing_escape": f"{clears} of {len(walls)}"}


def backstop_report(repeat: int = 3) -> list[dict[str, Any]]:
    """The rows of ``avoidopt bench --backstop``: each city size, then the real district."""
    from avoidopt.scenario import load_scenario, validate_scenario

    rows = [case(f"city-{n}", validate_scenario(_city(n), f"<city-{n}>"), repeat)
            for n in CITY_SIZES]
    rows.append(case("manhattan-midtown", load_scenario("manhattan-midtown"), repeat))
    return rows
