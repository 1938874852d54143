"""What ``avoidopt bench`` and ``avoidopt reproduce`` print: rich tables of their rows."""

from __future__ import annotations

from typing import Any

from rich.table import Table

from avoidopt.render import rows_table

# ---- bench ----

_BENCH_SHORT = {"variables": "n", "constraints": "m", "iterations": "it",
                "vm_solve_s": "vm_s", "solve_s": "solve_s", "ipopt_share": "in_ipopt",
                "linsolve_share": "linsolve", "evaluation_share": "evals",
                "node_only_solve_s": "nodes_s", "node_only_iterations": "nodes_it",
                "baseline_solve_s": "nlpsol_s", "baseline_iterations": "nlpsol_it",
                "ratio_to_baseline": "ratio", "handwritten_solve_s": "casadi_s",
                "handwritten_iterations": "casadi_it", "ratio_to_handwritten": "ratio_hw",
                "node_only_ratio_to_handwritten": "nodes_ratio_hw",
                "c_frontend_solve_s": "c_front_s", "c_frontend_ratio": "c/cyipopt",
                "c_frontend_ratio_to_baseline": "c_ratio",
                "c_frontend_ratio_to_handwritten": "c_ratio_hw",
                "node_only_c_frontend_ratio_to_handwritten": "nodes_c_ratio_hw"}
"""Shorter headings than the JSON keys, so the table fits a terminal."""


BENCH_COMPACT = ("scenario", "ipopt", "iterations", "backend", "solve_s",
                 "baseline_solve_s", "ratio_to_baseline", "ratio_to_handwritten")
"""The columns ``avoidopt bench`` prints by default (``--wide``: every one); < 100 wide."""


def bench_table(rows: list[dict[str, Any]], repeat: int, baseline: bool,
                wide: bool = False) -> Table:
    """The table ``avoidopt bench`` prints: :data:`BENCH_COMPACT`, or every column."""
    if not wide:
        cols = [c for c in BENCH_COMPACT if any(c in r for r in rows)
                and (baseline or "baseline" not in c and "handwritten" not in c)]
        shown = [{_BENCH_SHORT.get(c, c): r.get(c) for c in cols} for r in rows]
        return rows_table(f"avoidopt bench (median of {repeat} solves, s; --wide for more)",
                          shown, [_BENCH_SHORT.get(c, c) for c in cols], digits=4)
    cols = ["scenario", "ipopt", "variables", "constraints", "iterations", "compile_s",
            "vm_solve_s", "codegen_s", "backend", "solve_s", "range_s", "linsolve_share",
            "evaluation_share", "node_only_solve_s", "node_only_iterations"]
    c_front = any("c_frontend_solve_s" in r for r in rows)
    if c_front:
        cols += ["c_frontend_solve_s", "c_frontend_ratio"]
    if baseline:
        cols += ["baseline_solve_s", "baseline_iterations", "ratio_to_baseline"]
        cols += ["c_frontend_ratio_to_baseline"] if c_front else []
        if any("handwritten_solve_s" in r for r in rows):
            cols += ["handwritten_solve_s", "handwritten_iterations", "ratio_to_handwritten",
                     "node_only_ratio_to_handwritten"]
            cols += ["c_frontend_ratio_to_handwritten",
                     "node_only_c_frontend_ratio_to_handwritten"] if c_front else []
    shown = [{**{_BENCH_SHORT.get(c, c): None for c in cols},
              **{_BENCH_SHORT.get(k, k): v for k, v in r.items()},
              "range_s": f"{r['solve_min_s']:.4f}-{r['solve_max_s']:.4f}"} for r in rows]
    return rows_table(f"avoidopt bench (median of {repeat}; *_s in s, shares of a solve)",
                      shown, [_BENCH_SHORT.get(c, c) for c in cols], digits=4)


_TABLE1_SHORT = {"paper_iterations_est": "paper_it", "starting_point": "start",
                 "initialisation": "init", "iterations": "it", "paper_solve_s": "paper_s"}
"""Shorter headings for ``reproduce table1``'s columns."""


def reproduce_table(what: str, rows: list[dict[str, Any]]) -> Table:
    """``avoidopt reproduce table1``'s table, under 100 columns (Fig. 12 has its own)."""
    return rows_table(REPRODUCE_TITLES[what],
                      [{_TABLE1_SHORT.get(k, k): v for k, v in r.items()} for r in rows])


# ---- reproduce ----

REPRODUCE_TITLES = {
    "table1": "Table 1, hemisphere 1.2 s on: paper C++ on a 2.4 GHz iMac, its iterations "
              "estimated",
    "fig12": "Fig. 12: reference, shift chain and zero from states along the approach",
    "fig12-map": "Fig. 12 map: the guesses that solved each state",
}

_STATUS_SHORT = {"optimal": "ok", "infeasible": "infeas.", "iteration_limit": "it-limit",
                 "acceptable": "accept.", "time_limit": "time"}


def _solve_cell(r: dict[str, Any], g: str) -> str:
    s = r[f"{g}_status"]
    return f"{_STATUS_SHORT.get(s, s)} {r[f'{g}_iterations']}"


def fig12_table(title: str, rows: list[dict[str, Any]]) -> Table:
    """``reproduce fig12``'s table: each state's three solves (status, iterations).

    ``from`` is the chain link (t0, s) the shift started from; ``plan`` says whether any
    solve of the state, witnesses included, found a plan (``?``: none did).
    """
    shown = [{"t0_s": f"{r['t0_s']:.1f}", "clear_m": "-" if r["clearance_m"] is None
              else f"{r['clearance_m']:.0f}",
              "reference": _solve_cell(r, "reference"), "shift": _solve_cell(r, "shift"),
              "from_s": "-" if r["shift_from_s"] is None else f"{r['shift_from_s']:.1f}",
              "zero": _solve_cell(r, "zero"),
              "plan": ("yes" if r["plan_exists"] else "?") + (f" ({r['witness']})"
                                                              if r["witness"] else "")}
             for r in rows]
    return rows_table(title, shown)


def fig12_map_table(rows: list[dict[str, Any]]) -> Table:
    """``reproduce fig12-map``: one line per setting, one column per state (t0, s).

    A cell lists the guesses that solved: ``r`` reference, ``s`` shift, ``z`` zero;
    ``-`` none did, ``-+`` none did but a witness found a plan.
    """
    settings: dict[tuple, dict[str, str]] = {}
    times: list[str] = []
    for r in rows:
        t = f"{r['t0_s']:.1f}"
        if t not in times:
            times.append(t)
        cell = "".join(c for g, c in (("reference", "r"), ("shift", "s"), ("zero", "z"))
                       if r[f"{g}_solved"])
        cell = cell or ("-+" if r["plan_exists"] else "-")
        key = (f"{r['margin_m']:g}", "yes" if r["between_nodes"] else "no")
        settings.setdefault(key, {})[t] = cell
    shown = [{"margin_m": k[0], "chords": k[1], **{t: v.get(t, "") for t in times}}
             for k, v in settings.items()]
    return rows_table(REPRODUCE_TITLES["fig12-map"] + " (r reference, s shift, z zero; "
                      "- none, -+ none but a witness found a plan; columns t0 in s)", shown)
