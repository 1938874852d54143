"""The ``episode.json`` record of a receding-horizon simulation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.control.loop import Episode
from avoidopt.records.io import atomic_write_files, json_bytes, parquet_bytes
from avoidopt.records.result import SCHEMA_VERSION, package_versions
from avoidopt.scenario import scenario_hash


def flown_gauges(episode: Episode) -> dict[str, dict[str, float]]:
    """Smallest gauge of every PV along the flown samples: ``{name: {min_gauge, t_s}}``."""
    t = np.asarray(episode.flown.t)
    p = np.array(episode.flown.x)[:, :3]
    out = {}
    for pv in episode.scene_pvs:
        g = pv.gauge(p, t)
        k = int(np.argmin(g))
        out[pv.name] = {"min_gauge": float(g[k]), "t_s": float(t[k])}
    return out


def _with_probe(cycles: list[dict[str, Any]], key: str) -> list[float]:
    """Each cycle record's ``key`` time (s) plus its probe's."""
    return [c.get(key, 0.0) + (c["probe"] or {}).get(key, 0.0) for c in cycles]


def cycle_walls(cycles: list[dict[str, Any]]) -> list[float]:
    """Wall time (s) of each cycle's solves, probe included, from the record's cycles."""
    return _with_probe(cycles, "wall_s")


STARVED_SHARE = 0.5
"""A late cycle whose process was on a CPU for less than this share of the cycle's wall
time came late because the machine ran something else (on a virtual machine, the host
took the processor), not because its solves needed longer than the deadline."""


def starved(cycle: dict[str, Any]) -> bool:
    """Whether a late cycle record had the processor for less than :data:`STARVED_SHARE`."""
    return bool(cycle["late"]) and cycle.get("cpu_s", cycle["wall_s"]) < (
        STARVED_SHARE * cycle["wall_s"])


def cycle_cpus(cycles: list[dict[str, Any]]) -> list[float]:
    """CPU time (s) the process had in each cycle's solves, probe included."""
    return _with_probe(cycles, "cpu_s")


def cycle_wall_stats(cycles: list[dict[str, Any]]) -> dict[str, float | None]:
    """p50, p95 and max (s) of :func:`cycle_walls`."""
    wall = cycle_walls(cycles)
    if not wall:
        return {"p50": None, "p95": None, "max": None}
    return {"p50": float(np.percentile(wall, 50)), "p95": float(np.percentile(wall, 95)),
            "max": float(np.max(wall))}


def build_episode_record(episode: Episode) -> dict[str, Any]:
    """The self-describing record of an episode (plain JSON types, SI units, rad)."""
    problem = episode.problem
    sc = problem.scenario
    x = np.array(episode.flown.x)
    u = np.array(episode.flown.u)
    flown: dict[str, Any] = {"t": list(episode.flown.t)}
    for n, s in enumerate(STATE_NAMES):
        flown[s] = x[:, n].tolist()
    for n, c in enumerate(INPUT_NAMES):
        flown[c] = u[:, n].tolist()
    flown["mode"] = list(episode.flown.mode)
    flown["tracking_error_m"] = list(episode.flown.tracking_error_m)
    err = np.asarray(episode.flown.tracking_error_m, float)
    err = err[np.isfinite(err)]
    gauges = flown_gauges(episode)
    smallest = min(gauges.items(), key=lambda kv: kv[1]["min_gauge"], default=None)
    statuses: dict[str, int] = {}
    for c in episode.cycles:
        statuses[c.status] = statuses.get(c.status, 0) + 1
    st = episode.settings
    cycles = [c.to_record() for c in episode.cycles]
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": "episode",
        "scenario": {"name": sc.label, "source": sc.source, "hash": scenario_hash(sc),
                     "aircraft": problem.scene.aircraft.id},
        "simulation": episode.settings.model_dump(mode="json"),
        "init": episode.init,
        "units": {"position": "m", "angle": "rad", "speed": "m/s", "time": "s",
                  "throttle": "fraction of T_max(z, V)"},
        "horizon": {"N": problem.scene.N, "dt_s": problem.scene.dt_s,
                    "integrator": problem.scene.integrator},
        "bounds": _nominal_bounds(problem.scene),
        "rates": {"u_rate_per_s": problem.scene.u_rate.tolist(),
                  "gamma_rate_rps": float(problem.scene.gamma_rate_rps)},
        "trigger_time_s": episode.trigger_time_s,
        "triggers": episode.triggers,
        "flown": flown,
        "safety": {"margin_m": problem.scene.margin_m},
        "min_gauge": None if smallest is None else {"pv": smallest[0], **smallest[1]},
        "min_gauge_per_pv": gauges,
        "clearance": episode.clearance,
        "safe": (episode.clearance["safe"] if episode.clearance is not None
                 else all(g["min_gauge"] >= 1.0 - 1e-6 for g in gauges.values())),
        "backstop": _backstop(episode),
        "tracking": {"mode": episode.settings.tracking.mode,
                     "max_error_m": float(err.max()) if err.size else None,
                     "rms_error_m": float(np.sqrt(np.mean(err**2))) if err.size else None},
        "cycles": cycles,
        "solves": {"count": len(episode.cycles), "statuses": statuses},
        "deadline": {"mode": st.deadline, "deadline_s": st.deadline_time_s,
                     "iterations": st.deadline_iterations if st.deadline == "iterations"
                     else None},
        "deadline_s": st.deadline_time_s,
        "second_guess": {"setting": st.second_guess, "used": episode.second_guess,
                         "why": episode.second_guess_why},
        "startup": {"setting": st.startup, "solves": episode.startups},
        "deadline_misses": sum(1 for c in episode.cycles if c.late),
        "deadline_misses_starved": sum(1 for c in cycles if starved(c)),
        "probe_misses": sum(1 for c in episode.cycles if c.probe and c.probe.get("late")),
        "cycle_wall_s": cycle_wall_stats(cycles),
        "plans": [{"t0_s": pl.start_s, "status": pl.sol.status,
                   "nodes": {s: pl.nodes[:, n].tolist() for n, s in enumerate(STATE_NAMES)}}
                  for pl in episode.plans],
        "prohibited_volumes": [pv.to_record() for pv in episode.scene_pvs],
        "wall_s": episode.wall_s,
        "versions": package_versions(),
    }


def _backstop(episode: Episode) -> dict[str, Any]:
    """The backstop's part of an episode: its cost per cycle and every engagement."""
    walls = [c.backstop["wall_s"] for c in episode.cycles if c.backstop]
    cpus = [c.backstop.get("cpu_s", 0.0) for c in episode.cycles if c.backstop]
    engaged = [{"t_s": tr["t_s"], "escape": tr["escape"]["escape"],
                "clearance_m": tr["escape"]["clearance_m"], "pv": tr["escape"]["pv"],
                "clears": tr["escape"]["clears"], "why": tr.get("why")}
               for tr in episode.triggers if tr.get("plan_from") == "backstop"]
    return {"enabled": episode.settings.backstop,
            "cycle_s": {"p50": float(np.percentile(walls, 50)) if walls else None,
                        "p95": float(np.percentile(walls, 95)) if walls else None,
                        "max": float(np.max(walls)) if walls else None},
            "cpu_s": {"p95": float(np.percentile(cpus, 95)) if cpus else None,
                      "max": float(np.max(cpus)) if cpus else None},
            "engagements": engaged,
            "replaced_by_nlp": [c.t for c in episode.cycles
                                if c.action.startswith("adopted: an NLP plan replaces")]}


def write_episode(record: dict[str, Any], outdir: Path) -> Path:
    """Write ``episode.json`` and ``flown.parquet`` into ``outdir`` atomically.

    Returns the path of ``episode.json``.
    """
    path = Path(outdir) / "episode.json"
    atomic_write_files([(Path(outdir) / "flown.parquet", parquet_bytes(record["flown"])),
                        (path, json_bytes(record))])
    return path


def _nominal_bounds(scene) -> dict[str, list[float | None]]:
    """The scenario's nominal state and input bounds (SI, rad; None: none), for figures.

    Each solve of the episode had its own envelope (widened about an extreme start); the
    flown path is drawn against these.
    """
    def row(a) -> list[float | None]:
        return [float(v) if np.isfinite(v) else None for v in a]

    return {"x_lb": row(scene.x_lb), "x_ub": row(scene.x_ub), "u_lb": row(scene.u_lb),
            "u_ub": row(scene.u_ub)}
