"""Benchmarks: compile once, re-solve K times, and the same NLP through CasADi's ``nlpsol``.

Figures are medians of repeated runs in one process; the baseline runs in the same process
on the same compiled expressions, so the ratio is meaningful on a noisy machine.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import yaml

from avoidopt._resources import builtin_scenario
from avoidopt.experiments.dense import dense_report, district_report
from avoidopt.nlp import DEFAULT_OPTIONS, codegen, native
from avoidopt.nlp.cache import default_cache_dir
from avoidopt.nlp.codegen import LIBRARY
from avoidopt.nlp.library import ENV
from avoidopt.nlp.library import build as ipopt_build
from avoidopt.problem import AvoidanceProblem
from avoidopt.scenario import load_scenario, resolve_path, scenario_with, validate_scenario
from avoidopt.scenario.generate import city_grid


def casadi_baseline(problem: AvoidanceProblem, options: dict[str, Any],
                    repeat: int) -> dict[str, Any]:
    """Solve the compiled NLP with CasADi's bundled ``nlpsol("ipopt")`` from the same start.

    nlpsol gets the flat SX of the same tape and forms its own derivatives, as it would for
    a hand-written script.
    """
    nlp = problem.nlp
    opts = {k: v for k, v in options.items() if k != "sb"}
    sx = np.ones(nlp.n) if nlp.x_scaling is None else nlp.x_scaling
    sg = np.ones(nlp.m) if nlp.g_scaling is None else nlp.g_scaling
    so = nlp.obj_scaling
    if nlp.x_scaling is not None:
        # CasADi's Ipopt takes no user scaling: hand it the NLP already scaled the way
        # Ipopt's user-scaling scales ours (x~ = s_x x, g~ = s_g g, f~ = s_f f)
        opts["nlp_scaling_method"] = "none"
    # the flat SX of the same tape, as a hand-written CasADi script would give nlpsol
    sym = nlp.expressions()
    fg = ca.Function("fg", [sym["x"], sym["p"]], [sym["f"], sym["g"]])
    xs = ca.SX.sym("xs", nlp.n)
    ps = ca.SX.sym("p", len(nlp.params))
    f, g = fg(xs / ca.DM(sx), ps)
    f, g = so * f, ca.DM(sg) * g
    solver = ca.nlpsol("baseline", "ipopt", {"x": xs, "p": ps, "f": f, "g": g},
                       {"ipopt": {**opts, "sb": "yes"}, "print_time": False})
    problem.initialise(problem.scenario.init)
    x0 = np.nan_to_num(nlp.primal_values()) * sx
    p = nlp.param_values()
    lbx, ubx = (b * sx for b in nlp.variable_bounds())
    lbg, ubg = (b * sg for b in nlp.constraint_bounds(p))
    times, stats = [], {}
    for _ in range(repeat):
        t = time.perf_counter()
        solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - t)
        stats = solver.stats()
    return {"solve_s": statistics.median(times), "iterations": int(stats.get("iter_count", -1)),
            "status": str(stats.get("return_status", ""))}


_TIMER = re.compile(r"^\s*(\w[\w ]*?)\.+:\s+[\d.]+ \(sys:\s+[\d.]+ wall:\s+([\d.]+)\)",
                    re.M)


def ipopt_breakdown(problem: AvoidanceProblem) -> dict[str, float]:
    """Where Ipopt's time goes in one more solve, from its own timing statistics.

    Returns the shares of Ipopt's wall time spent in the linear solver (``PDSystemSolver``,
    that is MUMPS factorisations and back-solves), in function evaluations (the callbacks,
    cyipopt and Ipopt's own bookkeeping of them) and elsewhere in Ipopt. The extra output
    costs about 2 ms, so this solve is not one of the timed ones.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ipopt.txt"
        problem.solve(options={"output_file": str(out), "file_print_level": 3,
                               "print_timing_statistics": "yes"})
        text = out.read_text(encoding="utf-8", errors="replace") if out.is_file() else ""
    wall = {name.replace(" ", ""): float(t) for name, t in _TIMER.findall(text)}
    total = wall.get("OverallAlgorithm")
    if not total:
        return {}
    linsolve = wall.get("PDSystemSolverTotal", 0.0) / total
    evaluation = wall.get("FunctionEvaluations", 0.0) / total
    return {"linsolve_share": linsolve, "evaluation_share": evaluation,
            "ipopt_other_share": max(0.0, 1.0 - linsolve - evaluation)}


def _timed_solves(problem: AvoidanceProblem, repeat: int) -> dict[str, Any]:
    solve_s, outside_share, sol = [], [], None
    for _ in range(repeat):
        sol = problem.solve()
        solve_s.append(sol.timings["solve_s"])
        outside_share.append(1.0 - sol.timings["callback_s"] / sol.timings["solve_s"])
    assert sol is not None
    return {"status": sol.status, "iterations": sol.iterations,
            "solve_s": statistics.median(solve_s), "solve_min_s": min(solve_s),
            "solve_max_s": max(solve_s), "ipopt_share": statistics.median(outside_share)}


def _compiled(scenario: Any, repeat: int) -> tuple[AvoidanceProblem, dict[str, Any]]:
    """Compile for the virtual machine, time it; then through the C library where gcc is."""
    t = time.perf_counter()
    problem = AvoidanceProblem(scenario)
    row: dict[str, Any] = {"variables": problem.nlp.n, "constraints": problem.nlp.m,
                           "build_s": problem.timings["build_s"],
                           "compile_s": time.perf_counter() - t}
    vm = _timed_solves(problem, repeat)
    row.update(vm, vm_solve_s=vm["solve_s"], codegen_s=None, backend="sx")
    if codegen.compiler() is not None:
        folder = default_cache_dir()
        key = problem.nlp.key
        target = (folder / key / LIBRARY if folder is not None and (folder / key).is_dir()
                  else Path(tempfile.mkdtemp(prefix="avoidopt-")) / LIBRARY)
        t = time.perf_counter()
        library = target if target.is_file() else codegen.build_library(problem.nlp, target)
        if library is not None:
            row["codegen_s"] = time.perf_counter() - t
            codegen.attach_library(problem.nlp, library)
            row.update(_timed_solves(problem, repeat), backend="c")
            if native.unavailable(problem.nlp) == "":
                # the same solves with Ipopt's C interface calling the library directly
                before, problem.frontend = problem.frontend, "c"
                c = _timed_solves(problem, repeat)
                problem.frontend = before
                row.update(c_frontend_solve_s=c["solve_s"], c_frontend_iterations=c["iterations"],
                           c_frontend_ratio=c["solve_s"] / row["solve_s"])
    return problem, row


HANDWRITTEN = Path(__file__).resolve().parents[2] / "benchmarks" / "hemisphere_casadi.py"
"""The Fig. 7 problem written directly in CasADi (in a source checkout, not the package)."""


def handwritten_solver() -> Callable[[], dict[str, Any]] | None:
    """``benchmarks/hemisphere_casadi.py``'s ``nlpsol``, one solve per call.

    None outside a source checkout.
    """
    if not HANDWRITTEN.is_file():
        return None
    spec = importlib.util.spec_from_file_location("hemisphere_casadi", HANDWRITTEN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.solver()


def _solve_s(problem: AvoidanceProblem, frontend: str | None) -> Callable[[], float]:
    """One solve of ``problem`` through ``frontend`` per call; its seconds."""
    def once() -> float:
        before, problem.frontend = problem.frontend, frontend
        try:
            return problem.solve().timings["solve_s"]
        finally:
            problem.frontend = before
    return once


def in_turns(arms: dict[str, Callable[[], float]], repeat: int) -> dict[str, float]:
    """Median seconds of each arm over ``repeat`` rounds of one call of every arm in turn.

    A slow stretch of a noisy machine then falls on every arm alike, so that the ratios
    of these medians hold where those of blocks timed one after another drift.
    """
    times: dict[str, list[float]] = {k: [] for k in arms}
    for _ in range(repeat):
        for k, once in arms.items():
            times[k].append(once())
    return {k: statistics.median(v) for k, v in times.items()}


def handwritten_comparison(problem: AvoidanceProblem, nodes: AvoidanceProblem | None,
                           repeat: int) -> dict[str, Any] | None:
    """The hand-written script beside ours, in turns (:func:`in_turns`).

    Arms: the default front end and (where the C library is attached) the C front end,
    with chords (``problem``) and node-only (``nodes``). Returns ``handwritten_*`` and the
    ``*ratio_to_handwritten`` of each arm, or None outside a checkout.
    """
    hand = handwritten_solver()
    if hand is None:
        return None
    first = hand()
    arms: dict[str, Callable[[], float]] = {"handwritten": lambda: hand()["solve_s"]}
    for label, prob in (("", problem), ("node_only_", nodes)):
        if prob is None:
            continue
        arms[label] = _solve_s(prob, prob.frontend)
        if native.unavailable(prob.nlp) == "":
            arms[label + "c_frontend_"] = _solve_s(prob, "c")
    med = in_turns(arms, repeat)
    out: dict[str, Any] = {"handwritten_solve_s": med.pop("handwritten"),
                           "handwritten_iterations": first["iterations"],
                           "handwritten_status": first["status"], "handwritten_rounds": repeat}
    for label, seconds in med.items():
        out[label + "ratio_to_handwritten"] = seconds / out["handwritten_solve_s"]
    return out


def bench_scenario(ref: str | Path, repeat: int = 5, baseline: bool = True,
                   node_only: bool = True) -> dict[str, Any]:
    """Benchmark one scenario; see the module docstring.

    The problem is compiled for CasADi's virtual machine (``compile_s``) and solved
    ``repeat`` times (``vm_solve_s``); where a C compiler exists the library is then built
    (``codegen_s``, 0 when the cache had it) and the solves are repeated through it. The
    figures without the ``vm_`` prefix are those of the last backend (``backend``).
    ``node_only_*`` are the same figures without the chords between nodes
    (``safety.between_nodes: false``); for ``hemisphere`` ``handwritten_*`` are those of
    the problem written directly in CasADi (``benchmarks/hemisphere_casadi.py``), timed
    in turns with ours (:func:`handwritten_comparison`): the ``*ratio_to_handwritten``
    come from those rounds, not from the blocks above.
    ``c_frontend_*`` are the library's solves repeated through the C front end
    (:mod:`avoidopt.nlp.native`), ``c_frontend_ratio`` their time over the default's.
    """
    path = resolve_path(ref)
    scenario = scenario_with(load_scenario(path), {"solver": {"codegen": False}})
    build = ipopt_build()
    problem, compiled = _compiled(scenario, repeat)
    row: dict[str, Any] = {"scenario": Path(path).stem,
                           "ipopt": f"{build.name} {build.ipopt}", **compiled, "repeat": repeat}
    row.update(ipopt_breakdown(problem))
    nodes_problem = None
    if node_only and scenario.safety.between_nodes:
        nodes_problem, nodes = _compiled(
            scenario_with(scenario, {"safety": {"between_nodes": False}}), repeat)
        row.update(node_only_solve_s=nodes["solve_s"], node_only_iterations=nodes["iterations"])
        if "c_frontend_solve_s" in nodes:
            row["node_only_c_frontend_solve_s"] = nodes["c_frontend_solve_s"]
    if baseline:
        options = {**DEFAULT_OPTIONS, **scenario.solver.ipopt}
        base = casadi_baseline(problem, options, repeat)
        row.update({"baseline_solve_s": base["solve_s"], "baseline_iterations": base["iterations"],
                    "baseline_status": base["status"],
                    "ratio_to_baseline": row["solve_s"] / base["solve_s"]})
        if "c_frontend_solve_s" in row:
            row["c_frontend_ratio_to_baseline"] = row["c_frontend_solve_s"] / base["solve_s"]
        if row["scenario"] == "hemisphere":
            row.update(handwritten_comparison(problem, nodes_problem, repeat) or {})
    return row


def bench_other_build(scenarios: list[str], repeat: int, baseline: bool) -> list[dict[str, Any]]:
    """The same benchmark in a fresh process on the other Ipopt build.

    The binding is per process (:mod:`avoidopt.nlp.library`).
    """
    other = "bundled" if ipopt_build().name == "casadi" else "casadi"
    cmd = [sys.executable, "-m", "avoidopt.cli", "bench", *scenarios, "--repeat", str(repeat),
           "--ipopt", "current", "--json"] + ([] if baseline else ["--no-baseline"])
    done = subprocess.run(cmd, env={**os.environ, ENV: other}, capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"bench on the {other} Ipopt failed: {done.stderr.strip()[-500:]}")
    return json.loads(done.stdout)["results"]


def _hemisphere_base() -> dict[str, Any]:
    return yaml.safe_load(builtin_scenario("hemisphere").read_text(encoding="utf-8"))


def _timed_case(data: dict[str, Any], label: str, repeat: int) -> dict[str, Any]:
    # CasADi's virtual machine throughout, so that every row measures the same backend
    data = {**data, "solver": {**data.get("solver", {}), "codegen": False}}
    t = time.perf_counter()
    scenario = validate_scenario(data, f"<{label}>")
    load_s = time.perf_counter() - t
    t = time.perf_counter()
    problem = AvoidanceProblem(scenario)
    compile_s = time.perf_counter() - t
    times, sol = [], None
    for _ in range(repeat):
        sol = problem.solve()
        times.append(sol.timings["solve_s"])
    assert sol is not None
    return {"case": label, "pvs_total": len(scenario.pvs), "pvs_in_model": len(problem.data.pvs),
            "variables": problem.nlp.n, "constraints": problem.nlp.m, "status": sol.status,
            "iterations": sol.iterations, "load_s": load_s, "compile_s": compile_s,
            "solve_s": statistics.median(times)}


def scaling_report(repeat: int = 3, progress: Callable[[str], None] | None = None
                   ) -> dict[str, list[dict[str, Any]]]:
    """The three scaling tables of issue 3, on generated variants of ``hemisphere``.

    Every case runs on CasADi's virtual machine (no C library), so rows compare.

    * reachable PVs 1, 2, 5, 10, 20: the dome plus boxes of a city grid placed within reach
      beside the path;
    * horizon N 25, 50, 100 at t_f = 20 s;
    * total PVs 10, 1,000, 10,000: the dome plus a city grid beyond reach, against the dome
      alone;
    * dense: cities of 10 to 10,000 buildings about the track, all in reach, and the Buea
      campus (:mod:`avoidopt.experiments.dense`; the C library where it is built);
    * district: each real district shipped (``manhattan-midtown``), its first solve,
      re-solve and certificate, and its episode's late cycles and cycle wall times.
    """
    base = _hemisphere_base()
    dome = base["prohibited_volumes"]
    out: dict[str, list[dict[str, Any]]] = {"reachable": [], "horizon": [], "total": []}
    tick = progress or (lambda _text: None)  # each table's rows as they are done

    def row(table: str, data: dict[str, Any], label: str) -> None:
        out[table].append(_timed_case(data, label, repeat))
        tick(label)

    for k in (1, 2, 5, 10, 20):
        extra = city_grid(k - 1, 1, spacing_m=150.0, origin_m=(300.0, -900.0), seed=k)
        row("reachable", {**base, "prohibited_volumes": dome + extra}, f"reachable-{k}")
    for n in (25, 50, 100):
        row("horizon", {**base, "horizon": {"N": n, "tf_s": 20.0}}, f"N-{n}")
    row("total", base, "dome-only")
    for total, (nx, ny) in ((10, (3, 3)), (1000, (37, 27)), (10000, (111, 90))):
        far = city_grid(nx, ny, spacing_m=200.0, origin_m=(-12000.0, 6000.0), seed=total)
        row("total", {**base, "prohibited_volumes": dome + far}, f"total-{total}")
    out["dense"] = dense_report(repeat)
    tick("dense")
    out["district"] = district_report(repeat)
    tick("district")
    return out
