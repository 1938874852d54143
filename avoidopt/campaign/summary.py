"""A campaign's answer per grid point: success rates with intervals, solve-time tails."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

Z95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: two-sided 95 % intervals."""


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    return lo, 1.0 if successes == n else min(1.0, centre + half)


def tails(name: str, times: list[float]) -> dict[str, float | None]:
    """``name_p50``, ``name_p95`` and ``name_max`` of ``times`` (s; None if there are none)."""
    if not times:
        return {f"{name}_p50": None, f"{name}_p95": None, f"{name}_max": None}
    return {f"{name}_p50": float(np.percentile(times, 50)),
            f"{name}_p95": float(np.percentile(times, 95)), f"{name}_max": max(times)}


def summarise(rows: list[dict[str, Any]], grid: list[str]) -> list[dict[str, Any]]:
    """One row per combination of the ``grid`` fields' values.

    For episodes (``mode: simulate``): cases, safe ones with a 95 % Wilson interval,
    triggered ones, deadline misses (all, those with the processor for less than half
    their wall time, and per cycle), p50, p95 and max over all cycles of the
    cycles' solve wall times (``solve_s``) and of the same with the probe (``cycle_s``),
    the largest iteration count and the smallest clearance. For approaches (``mode:
    approach``): see :func:`_approach`. For single solves: cases,
    certificate passes with their interval, and solve-time p95 and max.
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(f"param:{k}")) for k in grid), []).append(r)
    out = []
    for key, rs in groups.items():
        n = len(rs)
        row: dict[str, Any] = dict(zip(grid, key, strict=True))
        if "safe" in rs[0]:
            safe = sum(bool(r.get("safe")) for r in rs)
            lo, hi = wilson(safe, n)
            solves = sum(int(r.get("solves") or 0) for r in rs)
            misses = sum(int(r.get("deadline_misses") or 0) for r in rs)
            walls = [w for r in rs for w in cycle_walls(r)]
            solve = [w for r in rs for w in cycle_walls(r, "solve_wall_s")]
            row.update(cases=n, safe=safe, safe_rate=safe / n, safe_ci95=f"{lo:.3f}-{hi:.3f}",
                       triggered=sum(r.get("trigger_time_s") is not None for r in rs),
                       cycles=solves, deadline_misses=misses,
                       deadline_misses_starved=sum(int(r.get("deadline_misses_starved") or 0)
                                                   for r in rs),
                       deadline_miss_rate=misses / solves if solves else None,
                       **tails("solve_s", solve), **tails("cycle_s", walls),
                       iterations_max=max((r["iterations_max"] for r in rs
                                           if r.get("iterations_max") is not None),
                                          default=None),
                       min_clearance_m=min((r["min_clearance_m"] for r in rs
                                            if r.get("min_clearance_m") is not None),
                                           default=None))
        elif "shift_only" in rs[0]:
            row.update(cases=n, **_approach(rs))
        else:
            passed = sum(bool(r.get("certificate_passed")) for r in rs)
            lo, hi = wilson(passed, n)
            row.update(cases=n, certified=passed, certified_ci95=f"{lo:.3f}-{hi:.3f}",
                       solve_s_p95=_pooled(rs, "solve_s", 95),
                       solve_s_max=max((r["solve_s"] for r in rs
                                        if r.get("solve_s") is not None), default=None))
        out.append(row)
    return out


def cycle_walls(row: dict[str, Any], key: str = "cycle_wall_s") -> list[float]:
    """A row's cycle wall times (s), probe included (``solve_wall_s``: without it)."""
    value = row.get(key)  # a list, JSON text in Parquet, or pandas' array
    if isinstance(value, str):
        value = json.loads(value)
    return [] if value is None else [float(w) for w in value]  # a list, or pandas' array


def _pooled(rows: list[dict[str, Any]], key: str, q: float) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return float(np.percentile(values, q)) if values else None


def _approach(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Fig. 12 approaches: traps where shift solves a state reference fails, and the reverse.

    Each with its 95 % Wilson interval over traps (the states of one trap are not
    independent draws), and the states pooled: compared, every guess solved, shift only,
    reference only, none, and none while a witness found a plan.
    """
    ok = [r for r in rows if r.get("states") is not None]
    n = len(ok)
    out: dict[str, Any] = {"traps": n}
    for kind in ("shift_only", "reference_only"):
        k = sum(int(r[kind]) > 0 for r in ok)
        lo, hi = wilson(k, n)
        out.update({f"traps_{kind}": k, f"traps_{kind}_ci95": f"{lo:.3f}-{hi:.3f}"})
    for kind in ("states", "all", "shift_only", "reference_only", "none", "none_with_plan"):
        out[f"states_{kind}" if kind != "states" else "states"] = sum(int(r[kind]) for r in ok)
    return out
