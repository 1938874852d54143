"""Benchmarks: compile once, re-solve K times, and the same NLP through CasADi's ``nlpsol``.

Figures are medians of repeated runs in one process; the baseline runs in the same process
on the same compiled expressions, so the ratio is meaningful on a noisy machine.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.nlp import DEFAULT_OPTIONS
from avoidopt.problem import AvoidanceProblem
from avoidopt.scenario import load_scenario, resolve_path


def casadi_baseline(problem: AvoidanceProblem, options: dict[str, Any],
                    repeat: int) -> dict[str, Any]:
    """Solve the compiled NLP with CasADi's bundled ``nlpsol("ipopt")`` from the same start."""
    import casadi as ca

    nlp = problem.nlp
    sym = nlp.expressions()
    opts = {k: v for k, v in options.items() if k != "sb"}
    solver = ca.nlpsol("baseline", "ipopt", {"x": sym["x"], "p": sym["p"], "f": sym["f"],
                                            "g": sym["g"]},
                       {"ipopt": {**opts, "sb": "yes"}, "print_time": False})
    problem.initialise(problem.scenario.init)
    x0 = np.nan_to_num(nlp.primal_values())
    p = nlp.param_values()
    lbx, ubx = nlp.variable_bounds()
    lbg, ubg = nlp.constraint_bounds(p)
    times, stats = [], {}
    for _ in range(repeat):
        t = time.perf_counter()
        solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - t)
        stats = solver.stats()
    return {"solve_s": statistics.median(times), "iterations": int(stats.get("iter_count", -1)),
            "status": str(stats.get("return_status", ""))}


def bench_scenario(ref: str | Path, repeat: int = 5, baseline: bool = True) -> dict[str, Any]:
    """Benchmark one scenario; see the module docstring."""
    path = resolve_path(ref)
    scenario = load_scenario(path)
    t = time.perf_counter()
    problem = AvoidanceProblem(scenario)
    total_compile_s = time.perf_counter() - t
    solve_s, outside_share, iterations, status = [], [], None, None
    for _ in range(repeat):
        sol = problem.solve()
        solve_s.append(sol.timings["solve_s"])
        outside_share.append(1.0 - sol.timings["callback_s"] / sol.timings["solve_s"])
        iterations, status = sol.iterations, sol.status
    row: dict[str, Any] = {
        "scenario": Path(path).stem,
        "variables": problem.nlp.n,
        "constraints": problem.nlp.m,
        "status": status,
        "iterations": iterations,
        "build_s": problem.timings["build_s"],
        "compile_s": total_compile_s,
        "solve_s": statistics.median(solve_s),
        "solve_min_s": min(solve_s),
        "solve_max_s": max(solve_s),
        "ipopt_share": statistics.median(outside_share),
        "repeat": repeat,
    }
    if baseline:
        options = {**DEFAULT_OPTIONS, **scenario.solver.ipopt}
        base = casadi_baseline(problem, options, repeat)
        row.update({"baseline_solve_s": base["solve_s"], "baseline_iterations": base["iterations"],
                    "baseline_status": base["status"],
                    "ratio_to_baseline": row["solve_s"] / base["solve_s"]})
    return row
