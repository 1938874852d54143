"""Benchmark of ``SolverFactory('avoidopt')`` on generic Pyomo models: compile, solve, re-solve.

The model is a discretised nonlinear optimal-control problem written in plain Pyomo (no
avoidopt code builds it): ``N`` steps of ``x' = sin(x) + u`` by explicit Euler, a
path constraint ``x^2 + u <= 4`` at each step, quadratic cost; ``2 N`` constraints and
``2 N`` variables. The baseline in the same run is Pyomo's own NL writer on the same model:
what the ASL route (Pyomo's ``ipopt`` or ``cyipopt`` solvers) pays before Ipopt starts,
so the ratio says how avoidopt's compile compares with the step it replaces.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from typing import Any

import pyomo.environ as pyo

import avoidopt  # noqa: F401 (registers the solver)


def control_model(n: int) -> pyo.ConcreteModel:
    """``2 n`` variables and ``2 n`` constraints (``n`` dynamics, ``n`` path rows)."""
    m = pyo.ConcreteModel()
    m.K = pyo.RangeSet(0, n - 1)
    m.I = pyo.RangeSet(0, n)
    m.h = pyo.Param(initialize=5.0 / n, mutable=True)
    m.x0 = pyo.Param(initialize=1.0, mutable=True)
    m.x = pyo.Var(m.I, initialize=1.0)
    m.u = pyo.Var(m.K, bounds=(-2.0, 2.0), initialize=0.0)
    m.x[0].fix(1.0)
    m.start = pyo.Constraint(expr=m.x[1] == m.x0 + m.h * (pyo.sin(m.x0) + m.u[0]))
    m.dyn = pyo.Constraint(pyo.RangeSet(1, n - 1), rule=lambda m, k: m.x[k + 1] == m.x[k]
                           + m.h * (pyo.sin(m.x[k]) + m.u[k]))
    m.path = pyo.Constraint(m.K, rule=lambda m, k: m.x[k + 1] ** 2 + m.u[k] <= 4.0)
    m.obj = pyo.Objective(expr=sum(m.h * (m.x[i] ** 2 + m.u[k] ** 2)
                                   for i, k in zip(range(1, n + 1), range(n), strict=True)))
    return m


def pyomo_report(sizes: tuple[int, ...] = (500, 5000), repeat: int = 5) -> list[dict[str, Any]]:
    """One row per size: compile, first solve, re-solve after a parameter change, NL write.

    Times are seconds; re-solve and NL-write times are medians of ``repeat`` runs. Compiles
    run on CasADi's virtual machine (no C library).
    """
    os.environ.setdefault("AVOIDOPT_CODEGEN", "off")
    pyo.SolverFactory("avoidopt").solve(control_model(10))  # CasADi and cyipopt loaded
    rows = []
    for n in sizes:
        m = control_model(n)
        opt = pyo.SolverFactory("avoidopt")
        t = time.perf_counter()
        opt.set_instance(m)
        compile_s = time.perf_counter() - t
        t = time.perf_counter()
        first = opt.solve()
        first_s = time.perf_counter() - t
        first_iterations = opt.last.iterations
        resolve, iterations = [], []
        for k in range(repeat):
            m.x0 = 1.0 + 0.05 * (k + 1)  # a new initial state: same structure, no recompile
            t = time.perf_counter()
            res = opt.solve()
            resolve.append(time.perf_counter() - t)
            iterations.append(opt.last.iterations)
            assert str(res.solver.termination_condition) == "optimal"
        nl = []
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(repeat):
                t = time.perf_counter()
                m.write(os.path.join(tmp, "model.nl"), format="nl")
                nl.append(time.perf_counter() - t)
        rows.append({
            "constraints": opt._nlp.m, "variables": opt._nlp.n,
            "compile_s": round(compile_s, 3),
            "nl_write_s": round(statistics.median(nl), 3),
            "compile/nl_write": round(compile_s / statistics.median(nl), 2),
            "first_solve_s": round(first_s, 3),
            "first_iterations": first_iterations,
            "resolve_s": round(statistics.median(resolve), 3),
            "resolve_iterations": int(statistics.median(iterations)),
            "termination": str(first.solver.termination_condition),
        })
    return rows
