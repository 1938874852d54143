"""The ``result.json`` record of one solve, and the trajectory table beside it."""

from __future__ import annotations

import platform
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.nlp.library import build as ipopt_build
from avoidopt.ocp.culling import near_misses
from avoidopt.records.io import atomic_write_files, json_bytes, parquet_bytes
from avoidopt.records.summary import FULL_PVS, NEAR_M, summarise
from avoidopt.solution import Solution, denoise

SCHEMA_VERSION = 1
"""Version of the result record layout."""

_PACKAGES = ("avoidopt", "numpy", "scipy", "pyomo", "casadi", "cyipopt-wheels", "pydantic")


def package_versions() -> dict[str, str]:
    """Versions of Python, the packages the result depends on, and the Ipopt that solved.

    ``ipopt``, ``ipopt_build`` (``casadi`` or ``bundled``) and ``mumps`` come from the
    banner of the Ipopt cyipopt calls (:mod:`avoidopt.nlp.library`).
    """
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return {**out, **ipopt_build().to_record()}


def trajectory_columns(sol: Solution) -> dict[str, list[float]]:
    """Columns of the trajectory table, N + 1 rows.

    Inputs hold over the interval that starts at their node; the last row carries the
    terminal input u_f. Entries within :data:`~avoidopt.solution.NOISE` of zero are zero.
    """
    cols: dict[str, list[float]] = {"t": sol.t_s.tolist()}
    x = denoise(sol.x)
    for n, s in enumerate(STATE_NAMES):
        cols[s] = x[:, n].tolist()
    u_all = denoise(np.vstack([sol.u, sol.u_f]))
    for n, c in enumerate(INPUT_NAMES):
        cols[c] = u_all[:, n].tolist()
    return cols


def _limits(sol: Solution) -> dict[str, Any]:
    """The bounds the solve had (its envelope per node), the rate limits, x(t0) and u(t0)."""
    ctx, env = sol.context, sol.context.envelope

    def rows(a: np.ndarray) -> list[list[float | None]]:
        return [[float(v) if np.isfinite(v) else None for v in r] for r in a]

    return {"x0": sol.x0.tolist(), "u0": sol.u0.tolist(), "x_lb": rows(env.x_lb),
            "x_ub": rows(env.x_ub), "u_lb": rows(env.u_lb), "u_ub": rows(env.u_ub),
            "u_rate_per_s": ctx.u_rate_per_s.tolist(), "gamma_rate_rps": float(ctx.gamma_rate_rps),
            "widened": list(env.widened)}


def _pvs(sol: Solution) -> list[dict[str, Any]]:
    """Every PV of the scene: in the model or culled, with its smallest node gauge."""
    p = sol.x[:, :3]
    dropped = sol.culling.dropped if sol.culling is not None else ()
    culled = {pv.name: d for pv, d in dropped}
    every = list(sol.context.pvs) + [pv for pv, _ in dropped]
    order = {name: n for n, name in enumerate(sol.context.scene_order)}
    out = []
    for pv in sorted(every, key=lambda pv: order.get(pv.name, len(order))):
        g = pv.gauge(p, sol.t_s)
        # the gauge is L-Lipschitz: a node at gauge g < 1 is at least (1 - g) / L inside
        entry = {**pv.to_record(), "in_model": pv.name not in culled,
                 "min_gauge": float(np.min(g)), "min_gauge_node": int(np.argmin(g)),
                 "penetration_m_lower_bound": max(0.0, (1.0 - float(np.min(g)))
                                                  / pv.lipschitz)}
        if pv.name in culled:
            entry["culled"] = {"reason": sol.culling.reason(pv.name),
                               "distance_lower_bound_m": float(culled[pv.name])}
        out.append(entry)
    return out


def build_record(sol: Solution,
                 certifier: Callable[[dict[str, Any]], dict[str, Any]] | None = None
                 ) -> dict[str, Any]:
    """The self-describing record of a solve (plain JSON types), from the solution alone.

    ``certifier`` computes its certificate from the record: :func:`avoidopt.verify.certify`
    (the default) or a :class:`avoidopt.verify.service.Certifier` (in a second process).
    """
    ctx = sol.context
    ref = {"t": sol.t_s.tolist(),
           **{s: sol.x_ref[:, n].tolist() for n, s in enumerate(STATE_NAMES)}}
    record: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "scenario": {"name": ctx.scenario_name, "source": ctx.scenario_source,
                     "hash": ctx.scenario_hash, "aircraft": ctx.aircraft.id},
        "aircraft": ctx.aircraft.model_dump(mode="json"),
        "status": sol.status,
        "termination": str(sol.termination),
        "solver_message": sol.message,
        "iterations": sol.iterations,
        "objective": sol.objective,
        "init": sol.init,
        "timings": {k: float(v) for k, v in sol.timings.items()},
        "backend": sol.backend,
        "frontend": sol.frontend,
        "sizes": dict(ctx.sizes),
        "horizon": {"N": ctx.N, "dt_s": ctx.dt_s, "integrator": ctx.integrator},
        "t0_s": sol.t0_s,
        "limits": _limits(sol),
        "safety": {**sol.tightening.to_record(), **sol.safety.to_record(),
                   "clearance_achieved_m": None},
        "units": {"position": "m", "angle": "rad", "speed": "m/s", "time": "s",
                  "throttle": "fraction of T_max(z, V)"},
        "trajectory": trajectory_columns(sol),
        "terminal_input": denoise(sol.u_f).tolist(),
        "reference": ref,
        "prohibited_volumes": _pvs(sol),
        "inside_at_start": list(sol.inside),
        "soft": None if sol.slack is None else {
            "penalty": ctx.soft_penalty, "slack": sol.slack},
        "culling": sol.culling.to_record() if sol.culling is not None else None,
        "duals": {"y": {j: v.tolist() for j, v in sol.y.items()},
                  "eta": {j: v.tolist() for j, v in sol.eta.items()}},
        "versions": package_versions(),
    }
    if certifier is None:
        from avoidopt.verify import certify as certifier
    record["certificate"] = certifier(record)
    record["safety"]["clearance_achieved_m"] = record["certificate"]["clearance"]["achieved_m"]
    if len(record["prohibited_volumes"]) > FULL_PVS:  # certified on every PV: summarised now
        summarise(record, _near_the_plan(sol))
    return record


def _near_the_plan(sol: Solution) -> set[str]:
    """Names of the PVs in the model and of those the plan comes near (:mod:`.summary`)."""
    dropped = sol.culling.dropped if sol.culling is not None else ()
    return {pv.name for pv in sol.context.pvs} | set(near_misses(
        dropped, sol.x, sol.t_s, sol.tightening.clearance_m + NEAR_M))


def write_result(record: dict[str, Any], outdir: Path) -> dict[str, Path]:
    """Write ``result.json`` and ``trajectory.parquet`` into ``outdir`` (made if missing).

    Both files are written atomically, as one (:func:`atomic_write_files`).
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = {"result": outdir / "result.json", "trajectory": outdir / "trajectory.parquet"}
    atomic_write_files([(paths["trajectory"], parquet_bytes(record["trajectory"])),
                        (paths["result"], json_bytes(record))])
    return paths
