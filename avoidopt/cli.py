"""The ``avoidopt`` command line: parse, dispatch, map errors to exit codes.

What each command prints is :mod:`avoidopt.render`. The library is imported inside each
command, on purpose: a bad argument is answered before Pyomo, CasADi and cyipopt load.
"""

from __future__ import annotations

import json
import re
import sys
import time
import traceback
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from avoidopt import render
from avoidopt.errors import AvoidoptError, InputError
from avoidopt.errors import Problem as InputProblem
from avoidopt.scenario.schema import Simulation

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Aircraft avoidance trajectories by online optimisation.")
out = Console(soft_wrap=True)
err = Console(stderr=True, soft_wrap=True)

EXIT_OK, EXIT_NOT_OPTIMAL, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3

Debug = Annotated[bool, typer.Option("--debug", help="Show tracebacks.")]
AsJson = Annotated[bool, typer.Option("--json", help="Print a JSON summary on stdout.")]
ScenarioArg = Annotated[str, typer.Argument(help="Scenario YAML file or built-in name.")]


def _run(debug: bool, body: Callable[[], int]) -> None:
    """Run a command body, mapping errors to one-line messages and exit codes."""
    try:
        code = body()
    except InputError as exc:
        for problem in exc.problems:
            err.print(f"error: {problem}", markup=False, highlight=False)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INPUT) from None
    except AvoidoptError as exc:
        err.print(f"error: {exc}", markup=False, highlight=False)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INPUT) from None
    except KeyboardInterrupt:
        err.print("interrupted", markup=False)
        raise typer.Exit(130) from None
    except Exception as exc:  # a bug: say so briefly, trace under --debug
        err.print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for a "
                  "traceback)", markup=False, highlight=False)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INTERNAL) from None
    raise typer.Exit(code)


def _warn(scenario: Any) -> None:
    """Print the scenario's warnings, one line each, on stderr."""
    for w in scenario.warnings:
        err.print(f"warning: {w}", markup=False, highlight=False)


@app.command()
def solve(
    scenario: ScenarioArg,
    outdir: Annotated[Path | None, typer.Option("-o", "--outdir",
                                                help="Folder for result.json (default "
                                                     "results/<scenario>).")] = None,
    init: Annotated[str | None,
                    typer.Option(help="reference, separating, zero, turn:1, turn:-1, or a "
                                      "result.json path.")] = None,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Solve one scenario and write OUTDIR/result.json and OUTDIR/trajectory.parquet."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before the solver stack loads
        from avoidopt.records.io import writable_folder

        folder = writable_folder(outdir or Path("results") / sc.label)  # before the solve
        from avoidopt.verify.service import claim

        with claim() as certifier:  # imports the verifier while this process solves
            import avoidopt
            from avoidopt.records import build_record, write_result
            from avoidopt.records.guess import NAMED

            problem = avoidopt.compile(sc)
            _warn(problem.scenario)
            start = init if init is None or init in NAMED else str(Path(init).resolve())
            sol = problem.solve(init=start)
            record = build_record(sol, certifier)
        if certifier.note and debug:
            err.print(f"note: certificate computed in this process: {certifier.note}",
                      markup=False, highlight=False)
        paths = write_result(record, folder)
        if as_json:
            print(json.dumps(render.solve_summary(record, paths), indent=1))
        else:
            out.print(render.solve_table(record, paths))
        # an optimal status is not a safe plan: exit 0 needs the certificate as well
        safe = record["status"] == "optimal" and record["certificate"]["passed"]
        return EXIT_OK if safe else EXIT_NOT_OPTIMAL

    _run(debug, body)


@app.command()
def validate(scenario: ScenarioArg, as_json: AsJson = False, debug: Debug = False) -> None:
    """Load and check a scenario; report what it holds."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before the solver stack loads
        _warn(sc)
        from avoidopt.ocp import resolve

        data = resolve(sc)
        info = {"scenario": sc.label, "file": sc.source, "aircraft": data.aircraft.id,
                "N": data.N, "tf_s": data.N * data.dt_s, "integrator": data.integrator,
                "prohibited_volumes": [{"name": pv.name, "kind": pv.kind} for pv in sc.pvs]}
        if as_json:
            print(json.dumps(info, indent=1))
        else:
            kinds = ", ".join(f"{pv.name} ({pv.kind})" for pv in sc.pvs) or "none"
            out.print(f"ok: {sc.source}: aircraft {data.aircraft.id}, N={data.N}, "
                      f"tf={data.N * data.dt_s:g} s, {data.integrator}; PVs: {kinds}",
                      markup=False, highlight=False)
        return EXIT_OK

    _run(debug, body)


@app.command()
def show(scenario: ScenarioArg, as_json: AsJson = False, debug: Debug = False) -> None:
    """Build the Pyomo model and summarise it: sizes per block."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before Pyomo loads
        import pyomo.environ as pyo

        from avoidopt.ocp import build_model, resolve

        m = build_model(resolve(sc), name=sc.label)
        rows = []
        for kind in (pyo.Var, pyo.Constraint, pyo.Expression, pyo.Param):
            for comp in m.component_objects(kind, descend_into=True):
                rows.append({"component": comp.name, "type": kind.__name__, "size": len(comp),
                             "doc": (comp.doc or "")})
        if as_json:
            print(json.dumps({"scenario": sc.label, "components": rows}, indent=1))
        else:
            out.print(render.model_table(sc.label, rows))
        return EXIT_OK

    _run(debug, body)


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

            rows = pyomo_report(repeat=repeat)
            if as_json:
                print(json.dumps({"pyomo": rows}, indent=1))
            else:
                render.print_wide(out, render.rows_table(
                    f"SolverFactory('avoidopt'): compile, solve, re-solve (median of {repeat}; "
                    "baseline: Pyomo's NL writer)", rows))
            return EXIT_OK
        if scaling:
            tables = scaling_report(repeat)
            if as_json:
                print(json.dumps(tables, indent=1))
                return EXIT_OK
            for name, rows in tables.items():
                render.print_wide(out, render.rows_table(f"scaling: {name} (median of {repeat})",
                                                         rows))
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
        render.print_wide(out, render.bench_table(rows, repeat, baseline))
        return EXIT_OK

    _run(debug, body)


@app.command()
def verify(
    record_file: Annotated[Path, typer.Argument(help="A result.json or episode.json.")],
    scenario: Annotated[str | None, typer.Option(
        "--scenario", "-s", help="Check against this scenario's own PVs, aircraft and "
                                 "clearance instead of the record's.")] = None,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Re-check a record on its own: clearance, steady flight, dynamics, bounds, rates."""

    def body() -> int:
        label = str(record_file)
        record = _read_record(record_file)  # read before the verifier (cvxpy) loads
        from avoidopt.verify import certify, check_episode

        episode = record.get("kind") == "episode"
        try:
            cert = (check_episode(record, scenario=scenario) if episode
                    else certify(record, scenario=scenario))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError([InputProblem(label, "", f"not a complete "
                                           f"{'episode' if episode else 'result'} record "
                                           f"({type(exc).__name__}: {exc})")]) from None
        if as_json:
            print(json.dumps({"file": label, "passed": cert["passed"], "certificate": cert},
                             indent=1))
        else:
            out.print(render.verify_table(label, cert, episode))
        return EXIT_OK if cert["passed"] else EXIT_NOT_OPTIMAL

    _run(debug, body)


@app.command()
def reproduce(
    what: Annotated[str, typer.Argument(help="table1 (warm starts, hemisphere) or fig12 "
                                             "(the four-cylinder trap).")],
    repeat: Annotated[int, typer.Option("--repeat", "-k", min=1,
                                        help="Solves per Table 1 row (median time).")] = 5,
    cycle: Annotated[float, typer.Option(help="Fig. 12: spacing (s) of the approach "
                                              "states.")] = 1.2,
    until: Annotated[float, typer.Option(help="Fig. 12: last approach state (s).")] = 6.0,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Reproduce the paper's Table 1 or Fig. 12, our figures beside the paper's."""

    def body() -> int:
        from avoidopt.experiments.reproduce import fig12, table1

        if what not in render.REPRODUCE_TITLES:
            raise InputError([InputProblem("<command line>", "WHAT",
                                           f"must be table1 or fig12, got {what!r}")])
        rows = table1(repeat=repeat) if what == "table1" else fig12(cycle_s=cycle,
                                                                    t_max_s=until)
        if as_json:
            print(json.dumps({"reproduction": what, "rows": rows}, indent=1))
            return EXIT_OK
        render.print_wide(out, render.rows_table(render.REPRODUCE_TITLES[what], rows))
        return EXIT_OK

    _run(debug, body)


@app.command()
def plot(
    record_file: Annotated[Path, typer.Argument(help="A result.json or episode.json, or a "
                                                     "campaign's results.parquet.")],
    output: Annotated[Path | None, typer.Option("-o", "--output",
                                                help="Image file (default: figure.png beside "
                                                     "the record).")] = None,
    by: Annotated[str, typer.Option(help="Campaign figures: the grid field to group "
                                         "episodes by.")] = "simulation.init",
    debug: Debug = False,
) -> None:
    """Draw the paper-style figure of a record, or an encounter campaign's figure."""

    def body() -> int:
        if record_file.suffix == ".parquet":
            if not record_file.is_file():  # answered before matplotlib loads
                raise InputError([InputProblem(str(record_file), "", "cannot read: no such "
                                               "file")])
            from avoidopt.plot.campaign import plot_campaign

            path = output or record_file.with_name("campaign.png")
            try:
                plot_campaign(record_file, path, by)
            except OSError as exc:
                raise InputError([InputProblem(str(record_file), "", f"cannot read: {exc}")]
                                 ) from None
            except (KeyError, ValueError) as exc:
                raise InputError([InputProblem(str(record_file), "", str(exc))]) from None
            out.print(f"wrote {path}", markup=False, highlight=False)
            return EXIT_OK
        record = _read_record(record_file)  # read before matplotlib loads
        from avoidopt.plot import plot_record

        path = output or record_file.with_name("figure.png")
        try:
            plot_record(record, path)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError([InputProblem(str(record_file), "", f"not a complete record "
                                           f"({type(exc).__name__}: {exc})")]) from None
        out.print(f"wrote {path}", markup=False, highlight=False)
        return EXIT_OK

    _run(debug, body)


def _read_record(path: Path) -> dict[str, Any]:
    """A JSON record, or an input error naming the file."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError([InputProblem(str(path), "", f"cannot read: {exc.strerror}")]) \
            from None
    except ValueError as exc:
        raise InputError([InputProblem(str(path), "", f"not JSON: {exc}")]) from None
    if not isinstance(record, dict):
        raise InputError([InputProblem(str(path), "", "not a result or episode record")])
    return record


SCHEDULER = re.compile(r"^(local|((tcp|tls|ucx|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[^:/\s\[\]]+)"
                       r":\d{1,5})$")
"""What ``--scheduler`` takes: ``local``, or a Dask scheduler address with its port."""


@app.command()
def batch(
    campaign_file: Annotated[Path, typer.Argument(help="Campaign YAML file.")],
    outdir: Annotated[Path | None, typer.Option("-o", "--outdir",
                                                help="Output folder (default "
                                                     "results/<campaign>).")] = None,
    workers: Annotated[int, typer.Option("--workers", "-w", min=1,
                                         help="Worker processes.")] = 1,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address, or 'local' "
                                                       "for a LocalCluster of --workers "
                                                       "processes.")] = None,
    limit: Annotated[int | None, typer.Option(min=1, help="Run at most this many new "
                                                          "cases.")] = None,
    summary_table: Annotated[bool, typer.Option("--summary",
                                                help="Also print the answer per grid "
                                                     "point: success rates with 95 % "
                                                     "intervals, solve-time tails.")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Run a campaign of cases; one Parquet row per case, resumable."""

    def body() -> int:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        from avoidopt.campaign import load_campaign, run_campaign
        from avoidopt.campaign.summary import summarise

        if scheduler is not None and not SCHEDULER.match(scheduler):
            raise InputError([InputProblem(
                "<command line>", "--scheduler", f"{scheduler!r} is not 'local' or a "
                "scheduler address with a port (tcp://HOST:PORT, HOST:PORT)")])
        campaign = load_campaign(campaign_file)
        folder = outdir or Path("results") / campaign.label
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                      TimeRemainingColumn(), console=err, transient=True,
                      disable=as_json) as bar:
            task = bar.add_task(campaign.label, total=None, rate="")
            start = time.perf_counter()
            count = [0]

            def tick(_row: dict[str, Any]) -> None:
                count[0] += 1
                rate = count[0] / max(time.perf_counter() - start, 1e-9)
                bar.update(task, advance=1, rate=f"{rate:.2f} cases/s")

            todo = len(campaign.cases)
            bar.update(task, total=min(todo, limit) if limit else todo)
            summary = run_campaign(campaign, folder, workers, scheduler, limit, tick)
        statuses: dict[str, int] = {}
        for r in summary.rows:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        passed = sum(1 for r in summary.rows if r.get("certificate_passed"))
        info = {"campaign": campaign.label, "cases": summary.total, "skipped": summary.skipped,
                "ran": summary.ran, "rows": len(summary.rows), "statuses": statuses,
                "certificate_passed": passed, "wall_s": summary.wall_s,
                "cases_per_s": summary.throughput, "workers": summary.workers,
                "scheduler": scheduler, "results": str(summary.results)}
        groups = summarise(summary.rows, list(campaign.spec.grid)) if summary_table else None
        if groups is not None:
            info["summary"] = groups
        if as_json:
            print(json.dumps(info, indent=1))
        else:
            out.print(render.batch_table(info))
            if groups:
                render.print_wide(out, render.campaign_summary_table(
                    f"{campaign.label}: per grid point (95 % Wilson intervals; s)", groups))
        return EXIT_OK

    _run(debug, body)


_SIM_INITS = typing.get_args(Simulation.model_fields["init"].annotation)
"""The initialisations ``simulation.init`` allows (the schema's ``Literal``)."""


@app.command()
def simulate(
    scenario: ScenarioArg,
    init: Annotated[str | None, typer.Option(help="Initial guess of each solve: shift, "
                                                  "shift-duals, reference or zero (default: "
                                                  "the scenario's simulation.init).")] = None,
    outdir: Annotated[Path | None, typer.Option("-o", "--outdir",
                                                help="Folder for episode.json (default "
                                                     "results/<scenario>).")] = None,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Fly a receding-horizon episode: solve every cycle, trigger, override; write episode.json."""

    def body() -> int:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from avoidopt.scenario import load_scenario

        if init is not None and init not in _SIM_INITS:
            raise InputError([InputProblem("<command line>", "--init",
                                           f"must be one of {', '.join(_SIM_INITS)}, "
                                           f"got {init!r}")])
        sc = load_scenario(scenario)  # bad input is answered before the solver stack loads
        from avoidopt.records.io import writable_folder

        folder = writable_folder(outdir or Path("results") / sc.label)  # before the episode
        import avoidopt
        from avoidopt.control import simulate as run_episode
        from avoidopt.records.episode import build_episode_record, write_episode

        problem = avoidopt.compile(sc)
        _warn(problem.scenario)
        duration = problem.scenario.simulation.duration_s
        with Progress(TextColumn("simulating {task.description}"), BarColumn(),
                      TextColumn("{task.completed:.1f} / {task.total:.1f} s simulated"),
                      TimeElapsedColumn(), console=err, transient=True,
                      disable=as_json) as bar:
            task = bar.add_task(problem.scenario.label, total=duration)
            episode = run_episode(problem, init=init,
                                  progress=lambda t: bar.update(task, completed=t))
        record = build_episode_record(episode)
        path = write_episode(record, folder)
        if as_json:
            print(json.dumps(render.episode_summary(record, path), indent=1))
        else:
            out.print(render.episode_table(record, path))
        return EXIT_OK if record["safe"] else EXIT_NOT_OPTIMAL

    _run(debug, body)


def _terminate(signum: int, _frame: Any) -> None:
    """SIGTERM or Ctrl-C: stop now, or just after the record being written is renamed.

    An exception would not do: raised inside an Ipopt callback, cyipopt would take it for a
    failed evaluation and the run would go on. Records are only ever renamed into place,
    so stopping between writes leaves every file whole and no temporary file behind.
    """
    import os

    from avoidopt.records import io

    code = 128 + signum
    err.print("interrupted" if signum == 2 else "terminated", markup=False)
    if io.writing():
        io.defer_exit(code)
        return
    os._exit(code)


def _one_line(message: Warning | str, category: type[Warning], *_: Any, **__: Any) -> str:
    return f"warning: {message}\n"


def main() -> None:
    """Console-script entry point.

    Once a command has finished (records renamed into place, output printed), the process
    ends without tearing down the interpreter: freeing the Pyomo model, CasADi and
    cyipopt objects module by module took 0.3 s of a 2 s ``avoidopt solve``.
    """
    import logging
    import os
    import signal
    import warnings

    warnings.formatwarning = _one_line  # a warning is one line on the command line
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    try:
        app()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    else:
        code = 0
    from avoidopt.verify.service import discard

    discard()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    logging.shutdown()
    os._exit(code)


if __name__ == "__main__":
    main()
