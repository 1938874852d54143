"""Reproduction of the paper's warm-start timings: Table 1 (Section IV.B).

:func:`table1` returns rows (plain dicts) with our figures beside the paper's; the
``avoidopt reproduce`` command prints them. Fig. 12 is :mod:`avoidopt.experiments.fig12`.
"""

from __future__ import annotations

import statistics
from typing import Any

from avoidopt.aircraft.simulate import fly
from avoidopt.guess import Shift
from avoidopt.problem import AvoidanceProblem
from avoidopt.problem import compile as compile_problem
from avoidopt.solution import Solution

PAPER_TABLE1_S = {("zero", "pretrigger"): 0.78, ("reference", "pretrigger"): 0.24,
                  ("shift", "pretrigger"): 0.26, ("zero", "posttrigger"): 0.75,
                  ("reference", "posttrigger"): 0.20, ("shift", "posttrigger"): 0.20}
"""Paper Table 1: solution times (s) of the forward problem 1.2 s later (C++, 2.4 GHz iMac)."""

PAPER_S_PER_ITERATION = 0.24 / 13
"""The paper's time per Ipopt iteration on Fig. 7 (0.24 s for 13 iterations)."""


def _timed(problem: AvoidanceProblem, repeat: int, **kwargs: Any) -> tuple[Solution, float]:
    """Solve ``repeat`` times with the same arguments; the last solution, median seconds."""
    times, sol = [], None
    for _ in range(repeat):
        sol = problem.solve(soft_fallback=False, **kwargs)
        times.append(sol.timings["solve_s"])
    assert sol is not None
    return sol, statistics.median(times)


def table1(scenario: str = "hemisphere", elapsed_s: float = 1.2,
           repeat: int = 5) -> list[dict[str, Any]]:
    """Forward problem ``elapsed_s`` later, initialised in each way, before and after the trigger.

    Pre-trigger the aircraft is on the reference (pilot's input held); post-trigger it
    is on the first solution. Besides the paper's three initialisations the rows hold
    the remedies for a start on the boundary: multipliers carried over, the same pushed
    towards the interior, and a shift of a less converged first solution (tol 1e-2).
    """
    problem = compile_problem(scenario)
    x0, u0 = problem.scene.x0, problem.scene.u0
    first = problem.solve(x0=x0, u0=u0, init="reference", t0_s=0.0, soft_fallback=False)
    loose = problem.solve(x0=x0, u0=u0, init="reference", t0_s=0.0, soft_fallback=False,
                          options={"tol": 1e-2, "acceptable_tol": 1e-2})
    loose_it = loose.iterations
    steps = round(elapsed_s / problem.scene.dt_s)
    x_pre = fly(problem.scene.aircraft, x0, u0, elapsed_s)[1][-1]
    starts = {"pretrigger": (x_pre, u0), "posttrigger": (first.x[steps], first.u[steps])}
    inits: list[tuple[str, Any, dict[str, Any]]] = [
        ("zero", "zero", {}),
        ("reference", "reference", {}),
        ("shift", Shift(first, elapsed_s), {}),
        ("shift + multipliers", Shift(first, elapsed_s, duals=True), {}),
        ("shift + multipliers, pushed inside", Shift(first, elapsed_s, duals=True),
         {"warm_start_bound_push": 1e-3, "warm_start_mult_bound_push": 1e-3, "mu_init": 1e-2}),
        ("shift of a less converged solution", Shift(loose, elapsed_s), {}),
    ]
    rows = []
    for phase, (x, u) in starts.items():
        for label, init, opts in inits:
            # the first solves belong to this compiled problem: refresh them if it rebuilt
            sol, med = _timed(problem, repeat, x0=x, u0=u, init=init, options=opts,
                              t0_s=elapsed_s)
            paper = PAPER_TABLE1_S.get((label, phase))
            rows.append({
                "initialisation": label, "starting_point": phase, "status": sol.status,
                "iterations": sol.iterations, "solve_s": med,
                "paper_solve_s": paper,
                "paper_iterations_est": None if paper is None
                else round(paper / PAPER_S_PER_ITERATION),
            })
    rows.append({"initialisation": "(first solve, tol 1e-2)", "starting_point": "t = 0",
                 "status": loose.status, "iterations": loose_it, "solve_s": None,
                 "paper_solve_s": None, "paper_iterations_est": None})
    return rows
