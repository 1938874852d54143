"""Measurement commands: ``bench`` and ``reproduce`` (the paper's Table 1 and Fig. 12)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from avoidopt import render, render_experiments
from avoidopt.cli._app import (
    EXIT_OK,
    AsJson,
    Debug,
    app,
    check_figure_path,
    out,
    progress,
    run,
)
from avoidopt.errors import InputError
from avoidopt.errors import Problem as InputProblem


def _rows_out(key: str, rows: list[dict], as_json: bool, title: str, wide: bool) -> int:
    """Print a report's rows as JSON (under ``key``) or as one table (whole with ``wide``)."""
    if as_json:
        print(json.dumps({key: rows}, indent=1))
    else:
        render.show(out, render.rows_table(title, rows), wide)
    return EXIT_OK


@app.command()
def bench(
    scenarios: Annotated[list[str] | None,
                         typer.Argument(help="Scenario files or built-in names.")] = None,
    repeat: Annotated[int, typer.Option("--repeat", "-k", min=1,
                                        help="Re-solves per scenario (median reported).")] = 5,
    baseline: Annotated[bool, typer.Option(help="Also solve through CasADi's nlpsol.")] = True,
    ipopt: Annotated[str, typer.Option(help="both: also run on the other Ipopt build (in a "
                                            "second process); current: this one only.")
                     ] = "both",
    scaling: Annotated[bool, typer.Option("--scaling",
                                          help="Run the scaling tables (reachable PVs, N, "
                                               "total PVs) instead.")] = False,
    pyomo: Annotated[bool, typer.Option("--pyomo",
                                        help="Benchmark SolverFactory('avoidopt') on a "
                                             "generic Pyomo model (1,000 and 10,000 "
                                             "constraints) instead.")] = False,
    backstop: Annotated[bool, typer.Option("--backstop",
                                           help="The recovery backstop's cost per cycle "
                                                "(p50, p95, max) at 100, 1,000 and 5,000 "
                                                "PVs and on a real district instead.")
                        ] = False,
    wide: Annotated[bool, typer.Option("--wide", help="Every column (about 220 wide): "
                                                      "sizes, shares, spreads, fronts.")
                    ] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Compile each scenario once, re-solve it K times, compare with CasADi's nlpsol."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        if ipopt not in ("both", "current"):
            raise InputError([InputProblem("<command line>", "--ipopt",
                                           f"must be both or current, got {ipopt!r}")])
        for s in scenarios or []:  # bad input is answered before CasADi and cyipopt load
            load_scenario(s)
        from avoidopt.experiments.bench import bench_other_build, bench_scenario, scaling_report

        if pyomo:
            from avoidopt.experiments.pyomo_bench import pyomo_report

            return _rows_out("pyomo", pyomo_report(repeat=repeat), as_json,
                             f"SolverFactory('avoidopt'): compile, solve, re-solve (median of "
                             f"{repeat}; baseline: Pyomo's NL writer)", wide)
        if backstop:
            from avoidopt.experiments.backstop_bench import backstop_report

            return _rows_out("backstop", backstop_report(repeat), as_json,
                             f"backstop: wall time per cycle, the library from two states "
                             f"({repeat} passes along the reference)", wide)
        if scaling:
            with progress("bench --scaling", None, as_json) as step:
                tables = scaling_report(repeat, step)
            if as_json:
                print(json.dumps(tables, indent=1))
                return EXIT_OK
            for name, rows in tables.items():
                render.show(out, render.rows_table(f"scaling: {name} (median of {repeat})",
                                                   rows), wide)
            return EXIT_OK
        if not scenarios:
            raise InputError([InputProblem("<command line>", "SCENARIOS",
                                           "give at least one scenario, or --scaling")])
        rows = [bench_scenario(s, repeat, baseline) for s in scenarios]
        if ipopt == "both":
            rows += bench_other_build(scenarios, repeat, baseline)
        if as_json:
            print(json.dumps({"results": rows}, indent=1))
            return EXIT_OK
        render.show(out, render_experiments.bench_table(rows, repeat, baseline, wide), wide)
        return EXIT_OK

    run(debug, body, as_json)


@app.command()
def reproduce(
    what: Annotated[str, typer.Argument(help="table1 (warm starts, hemisphere), fig12 (the "
                                             "approach to a four-cylinder trap) or "
                                             "fig12-map (the sweep of its settings).")],
    repeat: Annotated[int, typer.Option("--repeat", "-k", min=1,
                                        help="Solves per Table 1 row (median time).")] = 5,
    scenario: Annotated[str, typer.Option(help="Fig. 12: the trap (a file or built-in "
                                               "name).")] = "",
    cycle: Annotated[float, typer.Option(min=0.1, help="Fig. 12: spacing (s) of the "
                                                       "approach states.")] = 1.2,
    until: Annotated[float | None, typer.Option(min=0.0, help="Fig. 12: last approach "
                                                              "state (s); default 12 (6 for "
                                                              "fig12-map).")] = None,
    plot: Annotated[str, typer.Option(help="Fig. 12: draw the paper's figure of the first "
                                           "state where shift solved and reference did "
                                           "not, to this file.")] = "",
    paper: Annotated[bool, typer.Option("--paper", help="Fig. 12: the paper's PV "
                                                        "constraint (a point mass, at the "
                                                        "nodes only), not the "
                                                        "scenario's.")] = False,
    wide: Annotated[bool, typer.Option("--wide", help="Tables whole, past 100 "
                                                      "columns.")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Reproduce the paper's Table 1 or Fig. 12, our figures beside the paper's.

    fig12 flies the reference towards the trap and stops at the first state where the
    shift chain solved and the reference did not (or two states after no guess solved).
    """

    def body() -> int:
        from avoidopt.experiments import fig12

        if what not in render_experiments.REPRODUCE_TITLES:
            raise InputError([InputProblem("<command line>", "WHAT", "must be table1, fig12 "
                                           f"or fig12-map, got {what!r}")])
        if what == "table1":
            from avoidopt.experiments.reproduce import table1

            rows = table1(repeat=repeat)
            if as_json:
                print(json.dumps({"reproduction": what, "rows": rows}, indent=1))
            else:
                render.show(out, render_experiments.reproduce_table(what, rows), wide)
            return EXIT_OK
        if what == "fig12-map" and (plot or paper):  # the map sweeps the constraint
            raise InputError([InputProblem("<command line>", "--plot" if plot else "--paper",
                                           "is for fig12, not fig12-map")])
        if plot:  # before anything is solved
            check_figure_path(Path(plot), "--plot")
        if what == "fig12-map":
            t_max = 6.0 if until is None else until
            with progress("fig12-map", fig12.map_states(cycle, t_max), as_json) as step:
                rows = fig12.trap_map(scenario or fig12.MAP_SCENARIO, cycle_s=cycle,
                                      t_max_s=t_max, progress=step)
            if as_json:
                print(json.dumps({"reproduction": what, "rows": rows}, indent=1))
            else:
                render.show(out, render_experiments.fig12_map_table(rows), wide)
            return EXIT_OK
        t_max = 12.0 if until is None else until
        with progress("fig12", fig12.state_count(cycle, t_max), as_json) as step:
            found = fig12.reproduce(scenario or fig12.FIG12_SCENARIO, cycle_s=cycle,
                                    t_max_s=t_max, paper=paper, progress=step)
        report = found.to_json()
        if plot and found.figure(plot) is not None:
            report["finding"] += f" Figure: {plot}"
        if as_json:
            print(json.dumps({"reproduction": what, **report}, indent=1))
            return EXIT_OK
        render.show(out, render_experiments.fig12_table(report["title"], report["rows"]), wide)
        render.show(out, render.rows_table("settings beside the paper's", report["settings"]))
        out.print(report["finding"], markup=False, highlight=False)
        return EXIT_OK

    run(debug, body, as_json)
