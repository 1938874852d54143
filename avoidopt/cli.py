"""The ``avoidopt`` command line: parse, call, format errors. No mathematics here."""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from avoidopt.errors import AvoidoptError, InputError
from avoidopt.errors import Problem as InputProblem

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


def _print_rows(title: str, rows: list[dict[str, Any]], cols: list[str] | None = None,
                digits: int = 3) -> None:
    """A table of row dicts on stdout: floats to ``digits`` places, None as -.

    Wide enough not to wrap when piped.
    """
    t = Table(title=title)
    cols = list(rows[0]) if cols is None else cols
    for c in cols:
        t.add_column(c)
    for r in rows:
        t.add_row(*["-" if r[c] is None else f"{r[c]:.{digits}f}" if isinstance(r[c], float)
                    else str(r[c]) for c in cols])
    Console(width=None if out.is_terminal else 220).print(t)


def _summary(record: dict[str, Any], paths: dict[str, Path]) -> dict[str, Any]:
    return {
        "scenario": record["scenario"]["name"],
        "status": record["status"],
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


@app.command()
def solve(
    scenario: ScenarioArg,
    outdir: Annotated[Path | None, typer.Option("-o", "--outdir",
                                                help="Folder for result.json (default "
                                                     "results/<scenario>).")] = None,
    init: Annotated[str | None,
                    typer.Option(help="reference, zero, or a result.json path.")] = None,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Solve one scenario and write OUTDIR/result.json and OUTDIR/trajectory.parquet."""

    def body() -> int:
        import avoidopt
        from avoidopt.records import build_record, write_result

        problem = avoidopt.compile(scenario)
        _warn(problem.scenario)
        start = init if init in (None, "reference", "zero") else str(Path(init).resolve())
        sol = problem.solve(init=start)
        record = build_record(problem, sol)
        paths = write_result(record, outdir or Path("results") / problem.scenario.label)
        summary = _summary(record, paths)
        if as_json:
            print(json.dumps(summary, indent=1))
        else:
            t = Table(title=f"avoidopt solve {problem.scenario.label}", show_header=False)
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
            cl = record["certificate"]["clearance"]
            for pv in record["prohibited_volumes"]:
                deep = pv["penetration_m_lower_bound"]
                c = cl["pvs"][pv["name"]]
                t.add_row(f"{pv['name']}" + ("" if pv.get("in_model", True) else " (culled)"),
                          f"min gauge {pv['min_gauge']:.4f}, clearance "
                          f"{'' if c['exact'] else '>= '}{c['min_m']:.1f} m ({c['where']})" +
                          (f" (inside by at least {deep:.1f} m)" if deep > 0 else ""))
            t.add_row("clearance asked / achieved (m)",
                      f"{cl['margin_m']:.1f} / {cl['achieved_m']:.1f}"
                      + ("" if cl["passed"] else " - TOO CLOSE"))
            bn = record["certificate"]["between_nodes"]
            t.add_row("certificate (clearance, steady flight, dynamics, limits)",
                      "passed" if summary["certificate_passed"] else "FAILED")
            worst = min(bn["pvs"].items(), key=lambda kv: kv[1]["min_gauge"], default=None)
            if worst is not None:
                name, w = worst
                t.add_row("between nodes" + ("" if bn["enforced"] else " (not enforced)"),
                          f"min gauge {w['min_gauge']:.4f} ({name}, t = {w['t_s']:.2f} s)"
                          + ("" if bn["passed"] else " - ENTERS"))
            t.add_row("result", str(paths["result"]))
            out.print(t)
        # an optimal status is not a safe plan: exit 0 needs the certificate as well
        safe = record["status"] == "optimal" and record["certificate"]["passed"]
        return EXIT_OK if safe else EXIT_NOT_OPTIMAL

    _run(debug, body)


@app.command()
def validate(scenario: ScenarioArg, as_json: AsJson = False, debug: Debug = False) -> None:
    """Load and check a scenario; report what it holds."""

    def body() -> int:
        from avoidopt.ocp import resolve
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)
        _warn(sc)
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
        import pyomo.environ as pyo

        from avoidopt.ocp import build_model, resolve
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)
        m = build_model(resolve(sc), name=sc.label)
        rows = []
        for kind in (pyo.Var, pyo.Constraint, pyo.Expression, pyo.Param):
            for comp in m.component_objects(kind, descend_into=True):
                rows.append({"component": comp.name, "type": kind.__name__, "size": len(comp),
                             "doc": (comp.doc or "")})
        if as_json:
            print(json.dumps({"scenario": sc.label, "components": rows}, indent=1))
        else:
            t = Table(title=f"model {sc.label}")
            for col in ("component", "type", "size"):
                t.add_column(col)
            for r in rows:
                t.add_row(r["component"], r["type"], str(r["size"]))
            nv = sum(r["size"] for r in rows if r["type"] == "Var")
            nc = sum(r["size"] for r in rows if r["type"] == "Constraint")
            t.add_row("total", "Var / Constraint", f"{nv} / {nc}")
            out.print(t)
        return EXIT_OK

    _run(debug, body)


@app.command()
def bench(
    scenarios: Annotated[list[str] | None,
                         typer.Argument(help="Scenario files or built-in names.")] = None,
    repeat: Annotated[int, typer.Option("--repeat", "-k", min=1,
                                        help="Re-solves per scenario (median reported).")] = 5,
    baseline: Annotated[bool, typer.Option(help="Also solve through CasADi's nlpsol.")] = True,
    scaling: Annotated[bool, typer.Option("--scaling",
                                          help="Run the scaling tables (reachable PVs, N, "
                                               "total PVs) instead.")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Compile each scenario once, re-solve it K times, compare with CasADi's nlpsol."""

    def body() -> int:
        from avoidopt.bench import bench_scenario, scaling_report

        if scaling:
            tables = scaling_report(repeat)
            if as_json:
                print(json.dumps(tables, indent=1))
                return EXIT_OK
            for name, rows in tables.items():
                _print_rows(f"scaling: {name} (median of {repeat})", rows)
            return EXIT_OK
        if not scenarios:
            raise InputError([InputProblem("<command line>", "SCENARIOS",
                                           "give at least one scenario, or --scaling")])
        rows = [bench_scenario(s, repeat, baseline) for s in scenarios]
        if as_json:
            print(json.dumps({"results": rows}, indent=1))
            return EXIT_OK
        # shorter headings than the JSON keys, so the table fits a terminal
        short = {"variables": "n", "constraints": "m", "iterations": "it",
                 "vm_solve_s": "vm_s", "solve_s": "solve_s", "ipopt_share": "in_ipopt",
                 "linsolve_share": "linsolve", "evaluation_share": "evals",
                 "baseline_solve_s": "nlpsol_s", "baseline_iterations": "nlpsol_it",
                 "ratio_to_baseline": "ratio"}
        cols = ["scenario", "variables", "constraints", "iterations", "compile_s", "vm_solve_s",
                "codegen_s", "backend", "solve_s", "range_s", "ipopt_share", "linsolve_share",
                "evaluation_share"]
        if baseline:
            cols += ["baseline_solve_s", "baseline_iterations", "ratio_to_baseline"]
        shown = [{**{short.get(k, k): v for k, v in r.items()},
                  "range_s": f"{r['solve_min_s']:.4f}-{r['solve_max_s']:.4f}"} for r in rows]
        _print_rows(f"avoidopt bench (median of {repeat}; *_s in s, shares of a solve)", shown,
                    [short.get(c, c) for c in cols], digits=4)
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
        from avoidopt.verify import certify, check_episode

        label = str(record_file)
        record = _read_record(record_file)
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
            out.print(_verify_table(label, cert, episode))
        return EXIT_OK if cert["passed"] else EXIT_NOT_OPTIMAL

    _run(debug, body)


def _verify_table(label: str, cert: dict[str, Any], episode: bool) -> Table:
    """The table ``avoidopt verify`` prints."""
    t = Table(title=f"avoidopt verify {label}")
    for c in ("check", "figure", "result"):
        t.add_column(c)

    def row(check: str, figure: str, passed: bool) -> None:
        t.add_row(check, figure, "pass" if passed else "FAIL")

    if episode:
        for name, v in cert["flown"].items():
            row(f"flown {name}", f"min gauge {v['min_gauge']:.6f}", v["passed"])
        for name, v in cert.get("clearance", {}).items():
            row(f"flown {name} (scenario)", f"distance >= {v['min_m']:.2f} m", v["passed"])
    else:
        sc = cert.get("scenario")
        if sc is not None:
            row("scenario PVs in the record", f"{sc['pvs'] - len(sc['missing_from_record'])} of "
                f"{sc['pvs']}" + (f"; missing {', '.join(sc['missing_from_record'])}"
                                  if sc["missing_from_record"] else ""),
                not sc["missing_from_record"])
            row("initial state and horizon as in the scenario", "",
                sc["initial_state_matches"] and sc["horizon_matches"])
        for part in ("nodes", "terminal_ray"):
            for name, v in cert.get(part, {}).items():
                row(f"{part.replace('_', ' ')} {name}", f"min gauge {v['min_gauge']:.6f}",
                    v["passed"])
        cl = cert["clearance"]
        for name, v in cl["pvs"].items():
            row(f"clearance {name}", f"{'' if v['exact'] else '>= '}{v['min_m']:.2f} m at "
                f"{v['where']} (asked {cl['margin_m']:.2f} m)", v["passed"])
        st = cert["steady"]
        worst = max(abs(st["gamma_dot_rps"]), abs(st["chi_dot_rps"]), abs(st["V_dot_mps2"]))
        row("steady terminal flight (Eq. 21)", f"|rates| {worst:.1e}", st["passed"])
        df = cert["defect"]
        row("integrator defect", f"{df['max_node_defect_m']:.4f} m (bound "
            f"{df['bound_m'] if df['bound_m'] is None else round(df['bound_m'], 4)} m)",
            df["passed"])
        bn = cert.get("between_nodes")
        if bn is not None:
            for name, v in bn["pvs"].items():
                row(f"between nodes {name}" + ("" if bn["enforced"] else " (not enforced)"),
                    f"min gauge {v['min_gauge']:.6f}", v["passed"])
        for name, v in cert.get("limits", {}).items():
            if isinstance(v, dict):
                row(name.replace("_", " "), f"max violation {v['max_violation']:.2e} "
                    f"{v['where']}", v["passed"])
    t.add_row("all", "", "PASSED" if cert["passed"] else "FAILED")
    return t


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
        from avoidopt.control.reproduce import fig12, table1

        if what not in ("table1", "fig12"):
            raise InputError([InputProblem("<command line>", "WHAT",
                                           f"must be table1 or fig12, got {what!r}")])
        rows = table1(repeat=repeat) if what == "table1" else fig12(cycle_s=cycle,
                                                                    t_max_s=until)
        if as_json:
            print(json.dumps({"reproduction": what, "rows": rows}, indent=1))
            return EXIT_OK
        title = ("Table 1: forward problem 1.2 s later (hemisphere); paper: C++ on a 2.4 GHz "
                 "iMac, times only (iterations estimated at its 18.5 ms per iteration)"
                 if what == "table1" else
                 "Fig. 12: four-cylinder trap, states along the approach; paper: reference "
                 "fails (500 iterations), the shift chain solves")
        _print_rows(title, rows)
        return EXIT_OK

    _run(debug, body)


@app.command()
def plot(
    record_file: Annotated[Path, typer.Argument(help="A result.json or episode.json.")],
    output: Annotated[Path | None, typer.Option("-o", "--output",
                                                help="Image file (default: figure.png beside "
                                                     "the record).")] = None,
    debug: Debug = False,
) -> None:
    """Draw the paper-style figure of a result or episode record."""

    def body() -> int:
        from avoidopt.plot import plot_record

        record = _read_record(record_file)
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
                "cases_per_s": summary.throughput, "workers": workers,
                "scheduler": scheduler, "results": str(summary.results)}
        if as_json:
            print(json.dumps(info, indent=1))
        else:
            t = Table(title=f"avoidopt batch {campaign.label}", show_header=False)
            t.add_row("cases", f"{summary.total} ({summary.skipped} already done, "
                               f"{summary.ran} run now)")
            t.add_row("statuses", ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
            t.add_row("certificate passed", f"{passed} of {len(summary.rows)}")
            t.add_row("throughput", f"{summary.throughput:.2f} cases/s with {workers} "
                                    f"worker(s)" + (f" on {scheduler}" if scheduler else ""))
            t.add_row("results", str(summary.results))
            out.print(t)
        return EXIT_OK

    _run(debug, body)


_SIM_INITS = ("shift", "shift-duals", "reference", "zero")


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

        import avoidopt
        from avoidopt.control import simulate as run_episode
        from avoidopt.records.episode import build_episode_record, write_episode

        if init is not None and init not in _SIM_INITS:
            raise InputError([InputProblem("<command line>", "--init",
                                           f"must be one of {', '.join(_SIM_INITS)}, "
                                           f"got {init!r}")])
        problem = avoidopt.compile(scenario)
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
        path = write_episode(record, outdir or Path("results") / problem.scenario.label)
        iters = [c["iterations"] for c in record["cycles"]]
        times = [c["solve_s"] for c in record["cycles"]]
        summary = {
            "scenario": problem.scenario.label, "init": record["init"],
            "trigger_time_s": record["trigger_time_s"],
            "triggers": len(record["triggers"]), "solves": record["solves"],
            "median_iterations": float(np.median(iters)) if iters else None,
            "median_solve_s": float(np.median(times)) if times else None,
            "max_solve_s": max(times, default=None),
            "min_gauge": record["min_gauge"], "safe": record["safe"],
            "episode": str(path),
        }
        if as_json:
            print(json.dumps(summary, indent=1))
        else:
            t = Table(title=f"avoidopt simulate {problem.scenario.label}", show_header=False)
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
            for name, g in record["min_gauge_per_pv"].items():
                t.add_row(f"flown min gauge {name}", f"{g['min_gauge']:.4f} at {g['t_s']:.1f} s")
            t.add_row("flown path", "outside every PV" if record["safe"] else "ENTERS A PV")
            t.add_row("episode", str(path))
            out.print(t)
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


def main() -> None:
    """Console-script entry point."""
    import signal

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    app()


if __name__ == "__main__":
    main()
