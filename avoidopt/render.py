"""What the command line prints: summaries (JSON) and rich tables of records.

Plain functions of records and rows, so that notebooks can print the same tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table


def rows_table(title: str, rows: list[dict[str, Any]], cols: list[str] | None = None,
               digits: int = 3) -> Table:
    """A table of row dicts: floats to ``digits`` places, None as -."""
    t = Table(title=title)
    cols = list(rows[0]) if cols is None else cols
    for c in cols:
        t.add_column(c)
    for r in rows:
        t.add_row(*["-" if r[c] is None else f"{r[c]:.{digits}f}" if isinstance(r[c], float)
                    else str(r[c]) for c in cols])
    return t


WIDTH = 100
"""Columns a table fits in unless ``--wide`` (a terminal narrower than that: its width)."""


def fit(table: Table, width: int = WIDTH) -> Table:
    """``table`` with its rightmost columns left out until it fits ``width`` characters.

    Fits: every cell renders with no word cut (long text still wraps at spaces). A caption
    says how many columns were left out and where they are (``--wide``, ``--json``):
    columns are not squeezed into ellipses (``cas...``, ``hemisph...``).
    """
    def least(t: Table) -> int:  # the narrowest it renders without cutting a word
        return Console(width=10_000).measure(t).minimum

    dropped = 0
    while len(table.columns) > 2 and least(table) > width:  # a key and its value stay
        table.columns.pop()
        dropped += 1
    if dropped:
        more = f"{dropped} more column{'s' if dropped > 1 else ''}: --wide or --json"
        table.caption = f"{table.caption}; {more}" if table.caption else more
    return table


def show(console: Console, table: Table, wide: bool = False) -> None:
    """Print a table: within :data:`WIDTH` columns, or whole with ``wide``.

    Off a terminal (a pipe, a file) the table has no box, only a rule under its header,
    and the width is not the 80 columns rich assumes there.
    """
    for col in table.columns:  # a long path folds onto the next line, never "..."
        col.overflow = "fold"
    if not console.is_terminal:
        from rich import box

        table.box = box.SIMPLE_HEAD
    if wide:
        Console(width=None if console.is_terminal else 10_000, file=console.file).print(table)
        return
    width = min(WIDTH, console.width) if console.is_terminal else WIDTH
    (console if console.is_terminal else Console(width=width, file=console.file)).print(
        fit(table, width))




def initial_input(u0: dict[str, Any]) -> str:
    """``validate``'s line on u(t0): each input, the trimmed ones said so."""
    def part(key: str, text: str) -> str:
        return text + (" (trimmed)" if key in u0["trimmed"] else "")

    return ("u(t0): " + ", ".join([part("alpha_deg", f"alpha {u0['alpha_deg']:.2f} deg"),
                                   f"mu {u0['mu_deg']:g} deg",
                                   part("throttle", f"throttle {u0['throttle']:.3f}")])
            + (": trimmed for gamma_dot = V_dot = 0 at x(t0)" if u0["trimmed"] else ""))


# ---- solve ----

def solve_summary(record: dict[str, Any], paths: dict[str, Path],
                  wall_s: float | None = None) -> dict[str, Any]:
    """The JSON summary ``avoidopt solve --json`` prints (``wall_s``: the command's)."""
    return {
        "scenario": record["scenario"]["name"],
        "aircraft": _aircraft(record),
        "wall_s": wall_s,
        "status": record["status"],
        "termination": record["termination"],
        "safety": record["safety"]["verdict"],
        "iterations": record["iterations"],
        "objective": record["objective"],
        "timings": record["timings"],
        "sizes": record["sizes"],
        "min_gauge": {pv["name"]: pv["min_gauge"] for pv in record["prohibited_volumes"]},
        "certificate_passed": record["certificate"]["passed"],
        "clearance_m": {"asked": record["safety"]["margin_m"],
                        "achieved": record["certificate"]["clearance"]["achieved_m"],
                        "pvs": {k: v["min_m"] for k, v in
                                record["certificate"]["clearance"]["pvs"].items()}},
        "between_nodes_min_gauge": {k: v["min_gauge"] for k, v in
                                    record["certificate"]["between_nodes"]["pvs"].items()},
        "files": {k: str(v) for k, v in paths.items()},
    }


PV_NAMES_SHOWN = 6
"""PV names ``avoidopt validate`` lists before it counts the rest."""


def pv_list(pvs: Any) -> str:
    """``name (kind), ...`` for a few PVs; a count by kind and the first names for many."""
    if not pvs:
        return "none"
    if len(pvs) <= 2 * PV_NAMES_SHOWN:
        return ", ".join(f"{pv.name} ({pv.kind})" for pv in pvs)
    kinds: dict[str, int] = {}
    for pv in pvs:
        kinds[pv.kind] = kinds.get(pv.kind, 0) + 1
    first = ", ".join(pv.name for pv in pvs[:PV_NAMES_SHOWN])
    return (f"{len(pvs)} ({', '.join(f'{n} {k}' for k, n in kinds.items())}): {first} and "
            f"{len(pvs) - PV_NAMES_SHOWN} more (--json lists them)")


PV_ROWS = 12
"""PVs listed by ``avoidopt solve``, closest first, when the scene has more."""


def _aircraft(record: dict[str, Any]) -> str:
    ac = record.get("aircraft")
    return f"{ac['name']} ({ac['id']})" if isinstance(ac, dict) else str(
        record["scenario"].get("aircraft"))


_CERT_PARTS = {"clearance": "clearance", "steady": "steady terminal flight",
               "defect": "dynamics", "limits": "limits", "between_nodes": "between nodes",
               "record": "record", "margin": "margin", "summary": "summary",
               "scenario": "scenario"}
"""The certificate's parts as the solve table names them."""


def certificate_line(cert: dict[str, Any]) -> str:
    """``passed (...)``, or ``FAILED:`` and the parts that failed (the ray's descent said)."""
    if cert["passed"]:
        return "passed (clearance, steady flight, dynamics, limits)"
    failed = [k for k, v in cert.items() if isinstance(v, dict) and v.get("passed") is False]
    names = [_CERT_PARTS.get(k, k) for k in failed]
    if (cert.get("steady") or {}).get("reaches_ground_s") is not None:
        names[failed.index("steady")] += " (its ray reaches the ground)"
    return "FAILED: " + (", ".join(names) or "see avoidopt verify")


def solve_table(record: dict[str, Any], paths: dict[str, Path],
                wall_s: float | None = None) -> Table:
    """The table ``avoidopt solve`` prints (``wall_s``: the command's wall time so far)."""
    t = Table(title=f"avoidopt solve {record['scenario']['name']}", show_header=False)
    t.add_column(no_wrap=True)  # the labels whole; the values take the rest of the width
    t.add_column()
    t.add_row("aircraft", _aircraft(record))
    t.add_row("status", record["status"])
    if record["status"] != "optimal":
        t.add_row("message", record["solver_message"])
    t.add_row("iterations", str(record["iterations"]))
    t.add_row("objective", f"{record['objective']:.6g}")
    t.add_row("variables / constraints",
              f"{record['sizes']['variables']} / {record['sizes']['constraints']}")
    tm = record["timings"]
    t.add_row("build / compile / solve (s)",
              f"{tm['build_s']:.3f} / {tm['compile_s']:.3f} / {tm['solve_s']:.3f}"
              + (" (C library)" if record.get("backend") == "c" else ""))
    if wall_s is not None:
        t.add_row("wall time, whole command (s)", f"{wall_s:.2f}")
    cl = record["certificate"]["clearance"]
    pvs = record["prohibited_volumes"]
    shown = pvs
    if len(pvs) > PV_ROWS:  # a city: the closest PVs, then one line for the rest
        shown = sorted(pvs, key=lambda pv: cl["pvs"][pv["name"]]["min_m"])[:PV_ROWS]
    for pv in shown:
        deep = pv["penetration_m_lower_bound"]
        c = cl["pvs"][pv["name"]]
        t.add_row(escape(pv["name"]) + ("" if pv.get("in_model", True) else " (culled)"),
                  f"min gauge {pv['min_gauge']:.4f}, clearance "
                  f"{'' if c['exact'] else '>= '}{c['min_m']:.1f} m ({c['where']})" +
                  (f" (inside by at least {deep:.1f} m)" if deep > 0 else ""))
    if len(shown) < len(pvs):
        rest = [pv for pv in pvs if pv not in shown]
        culled = sum(not pv.get("in_model", True) for pv in rest)
        t.add_row(f"{len(rest)} more PVs ({culled} culled)",
                  f"each at least {min(cl['pvs'][pv['name']]['min_m'] for pv in rest):.1f} m "
                  "clear (result.json lists them)")
    summary = record.get("pv_summary")
    if isinstance(summary, dict):  # a dense scene: the far PVs summed up (records.summary)
        t.add_row(f"{summary.get('count')} more PVs, summarised",
                  f"each at least {summary.get('closest_m', float('nan')):.1f} m clear "
                  "(certified; verify with --scenario checks them again)")
    t.add_row("clearance asked / achieved (m)",
              f"{cl['margin_m']:.1f} / {cl['achieved_m']:.1f}"
              + ("" if cl["passed"] else " - TOO CLOSE"))
    bn = record["certificate"]["between_nodes"]
    t.add_row("certificate", certificate_line(record["certificate"]))
    worst = min(bn["pvs"].items(), key=lambda kv: kv[1]["min_gauge"], default=None)
    if worst is not None:
        name, w = worst
        t.add_row("between nodes" + ("" if bn["enforced"] else " (not enforced)"),
                  f"min gauge {w['min_gauge']:.4f} ({escape(name)}, t = {w['t_s']:.2f} s)"
                  + ("" if bn["passed"] else " - ENTERS"))
    t.add_row("result", escape(str(paths["result"])))
    return t


# ---- show ----

def model_table(label: str, rows: list[dict[str, Any]]) -> Table:
    """The table ``avoidopt show`` prints: components and their sizes."""
    t = Table(title=f"model {label}")
    for col in ("component", "type", "size"):
        t.add_column(col)
    for r in rows:
        t.add_row(r["component"], r["type"], str(r["size"]))
    nv = sum(r["size"] for r in rows if r["type"] == "Var")
    nc = sum(r["size"] for r in rows if r["type"] == "Constraint")
    t.add_row("total", "Var / Constraint", f"{nv} / {nc}")
    return t


# ---- batch ----

_SUMMARY_SHORT = {"safe_rate": "safe_share", "triggered": "trig",
                  "deadline_misses": "late", "deadline_misses_starved": "starved",
                  "deadline_miss_rate": "late_share", "solve_s_p50": "solve_p50",
                  "solve_s_p95": "solve_p95", "solve_s_max": "solve_max",
                  "cycle_s_p50": "cycle_p50", "cycle_s_p95": "cycle_p95",
                  "cycle_s_max": "cycle_max", "iterations_max": "it_max",
                  "min_clearance_m": "clear_m", "certified_ci95": "cert_ci95",
                  "traps_shift_only": "shift_only", "traps_shift_only_ci95": "shift_ci95",
                  "traps_reference_only": "ref_only", "traps_reference_only_ci95": "ref_ci95",
                  "states_all": "st_all", "states_none": "st_none",
                  "states_none_with_plan": "st_none_plan", "states_shift_only": "st_shift",
                  "states_reference_only": "st_ref"}
"""Shorter headings than the summary's keys (times in s), so the table fits a terminal."""


SUMMARY_WIDE_ONLY = frozenset({"safe_rate", "deadline_misses_starved", "deadline_miss_rate",
                               "solve_s_p50", "solve_s_max", "cycle_s_p50", "iterations_max",
                               "traps", "states_shift_only", "states_reference_only"})
"""Summary columns ``avoidopt batch --summary`` leaves to ``--wide`` (and ``--json``)."""


def campaign_summary_table(title: str, groups: list[dict[str, Any]],
                           wide: bool = False) -> Table:
    """The per-grid-point table ``avoidopt batch --summary`` prints.

    A grid field is headed by its last dotted part (``init`` for ``simulation.init``)
    unless two fields share it. Without ``wide``, the :data:`SUMMARY_WIDE_ONLY` columns
    are left out.
    """
    keys = [k for k in groups[0] if wide or k not in SUMMARY_WIDE_ONLY]
    tails = [k.rsplit(".", 1)[-1] for k in keys]
    short = {k: (t if "." in k and tails.count(t) == 1 else _SUMMARY_SHORT.get(k, k))
             for k, t in zip(keys, tails, strict=True)}
    return rows_table(title, [{short[k]: g[k] for k in keys} for g in groups],
                      [short[k] for k in keys])


# ---- batch ----

def batch_table(info: dict[str, Any]) -> Table:
    """The table ``avoidopt batch`` prints, from its JSON summary."""
    t = Table(title=f"avoidopt batch {info['campaign']}", show_header=False)
    t.add_row("cases", f"{info['cases']} ({info['skipped']} already done, "
                       f"{info['ran']} run now)")
    t.add_row("statuses", ", ".join(f"{k} {v}" for k, v in sorted(info["statuses"].items())))
    if info["certificate_passed"] is not None:
        t.add_row("certificate passed", f"{info['certificate_passed']} of {info['rows']}")
    t.add_row("throughput", f"{info['cases_per_s']:.2f} cases/s with {info['workers']} "
                            f"worker(s)" + (f" on {info['scheduler']}" if info["scheduler"]
                                            else ""))
    t.add_row("results", info["results"])
    return t


# ---- simulate ----

def episode_summary(record: dict[str, Any], path: Path) -> dict[str, Any]:
    """The JSON summary ``avoidopt simulate --json`` prints."""
    iters = [c["iterations"] for c in record["cycles"]]
    times = [c["solve_s"] for c in record["cycles"]]
    return {
        "scenario": record["scenario"]["name"], "init": record["init"],
        "trigger_time_s": record["trigger_time_s"],
        "triggers": len(record["triggers"]), "solves": record["solves"],
        "median_iterations": float(np.median(iters)) if iters else None,
        "median_solve_s": float(np.median(times)) if times else None,
        "max_solve_s": max(times, default=None),
        "cycle_wall_s": record["cycle_wall_s"], "deadline_s": record["deadline_s"],
        "deadline_misses": record["deadline_misses"], "probe_misses": record["probe_misses"],
        "second_guess": record.get("second_guess", {}).get("used"),
        "min_gauge": record["min_gauge"], "safe": record["safe"],
        "clearance": {k: v for k, v in (record.get("clearance") or {}).items()
                      if k != "closest"},
        "backstop": record.get("backstop"),
        "episode": str(path),
    }


def episode_table(record: dict[str, Any], path: Path) -> Table:
    """The table ``avoidopt simulate`` prints."""
    iters = [c["iterations"] for c in record["cycles"]]
    times = [c["solve_s"] for c in record["cycles"]]
    t = Table(title=f"avoidopt simulate {record['scenario']['name']}", show_header=False)
    t.add_row("initialisation", record["init"])
    trig = record["trigger_time_s"]
    t.add_row("trigger", "none" if trig is None else
              f"at {trig:.1f} s ({record['triggers'][0]['mode']}); "
              f"{len(record['triggers'])} in all")
    statuses = ", ".join(f"{k} {v}" for k, v in record["solves"]["statuses"].items())
    t.add_row("solves", f"{record['solves']['count']} ({statuses})")
    if iters:
        t.add_row("iterations median / max", f"{np.median(iters):.0f} / {max(iters)}")
        t.add_row("solve s median / max", f"{np.median(times):.3f} / {max(times):.3f}")
        w = record["cycle_wall_s"]
        t.add_row("cycle wall s p50 / p95 / max", f"{w['p50']:.3f} / {w['p95']:.3f} / "
                                                  f"{w['max']:.3f}")
    dl = record["deadline"]
    t.add_row(f"deadline ({dl['mode']})",
              (f"{dl['iterations']} iterations" if dl["mode"] == "iterations"
               else f"{dl['deadline_s']:.2f} s")
              + f": {record['deadline_misses']} late solve(s)"
              + (f" ({record['deadline_misses_starved']} with the CPU under half the time)"
                 if record.get("deadline_misses_starved") else "")
              + f", {record['probe_misses']} late probe(s)")
    if "second_guess" in record:
        sg = record["second_guess"]
        t.add_row("second guess", f"{sg['used']} ({sg['why']})")
    ups = (record.get("startup") or {}).get("solves") or []
    if ups:
        first = next((u for u in ups if u.get("used")), None)
        t.add_row("start-up solves", f"{len(ups)}; " + (
            f"the first plan from t0 {first['t0_s']:.1f} s back at {first['back_s']:.1f} s "
            f"({first['iterations']} iterations, {first['wall_s']:.1f} s)" if first
            else "no plan of theirs was shifted"))
    bs = record.get("backstop") or {}
    if bs.get("enabled"):
        c = bs["cycle_s"]
        cost = ("" if c["p95"] is None else
                f"{1e3 * c['p95']:.0f} / {1e3 * c['max']:.0f} ms a cycle (p95 / max); ")
        engaged = "; ".join(f"{e['escape']} at {e['t_s']:.1f} s ({e['why']})"
                            for e in bs["engagements"]) or "never engaged"
        replaced = bs.get("replaced_by_nlp") or []
        t.add_row("backstop", escape(cost + engaged + (
            f"; an NLP plan took over at {replaced[0]:.1f} s" if replaced else "")))
    cl = record.get("clearance")
    if cl is None:  # a record from before the verdict in metres
        for name, g in record["min_gauge_per_pv"].items():
            t.add_row(f"flown min gauge {escape(name)}",
                      f"{g['min_gauge']:.4f} at {g['t_s']:.1f} s")
        t.add_row("flown path", "outside every PV" if record["safe"] else "ENTERS A PV")
    else:
        for row in cl["closest"]:
            t.add_row(f"flown clearance {escape(str(row['pv']))}",
                      f"{row['min_m']:.1f} m at {row['t_s']:.1f} s"
                      + ("" if row["exact"] else " (lower bound)"))
        o = cl["others"]
        if o["count"]:
            t.add_row(f"flown clearance, {o['count']} other PV(s)",
                      f">= {o['min_m']:.1f} m")
        pv = escape(str(cl["pv"]))  # names are printed as they are, never read as markup
        t.add_row("flown path", (f"safe: {cl['min_m']:.1f} m from {pv}, "
                                 f"{cl['margin_m']:.1f} m asked" if cl["safe"] else
                                 f"NOT SAFE: {cl['min_m']:.1f} m from {pv} at "
                                 f"{cl['t_s']:.1f} s, {cl['margin_m']:.1f} m asked"))
    t.add_row("episode", escape(str(path)))
    return t
