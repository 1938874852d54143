"""Episode commands: ``simulate`` (one receding-horizon episode) and ``batch`` (a campaign)."""

from __future__ import annotations

import json
import re
import time
import typing
from pathlib import Path
from typing import Annotated, Any

import typer

from avoidopt import render
from avoidopt.cli._app import (
    EXIT_NOT_OPTIMAL,
    EXIT_OK,
    AsJson,
    Debug,
    ScenarioArg,
    app,
    err,
    out,
    progress,
    run,
    warn,
)
from avoidopt.errors import InputError
from avoidopt.errors import Problem as InputProblem
from avoidopt.scenario.simulation import Simulation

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
    wide: Annotated[bool, typer.Option("--wide", help="Every summary column (p50s, maxima, "
                                                      "starved misses, shares).")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Run a campaign of cases; one Parquet row per case, resumable."""

    def body() -> int:
        from avoidopt.campaign import load_campaign, run_campaign
        from avoidopt.campaign.summary import summarise

        if scheduler is not None and not SCHEDULER.match(scheduler):
            raise InputError([InputProblem(
                "<command line>", "--scheduler", f"{scheduler!r} is not 'local' or a "
                "scheduler address with a port (tcp://HOST:PORT, HOST:PORT)")])
        campaign = load_campaign(campaign_file)
        folder = outdir or Path("results") / campaign.label
        todo = len(campaign.cases)
        with progress(campaign.label, min(todo, limit) if limit else todo, as_json) as step:
            start = time.perf_counter()
            count = [0]

            def tick(_row: dict[str, Any]) -> None:
                count[0] += 1
                step(f"{count[0] / max(time.perf_counter() - start, 1e-9):.2f} cases/s")

            summary = run_campaign(campaign, folder, workers, scheduler, limit, tick,
                                   option="-o")
        statuses: dict[str, int] = {}
        for r in summary.rows:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        passed = (None if campaign.spec.mode == "approach"  # comparisons, no plan certified
                  else sum(1 for r in summary.rows if r.get("certificate_passed")))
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
            render.show(out, render.batch_table(info))
            if groups:
                table = render.campaign_summary_table(
                    f"{campaign.label}: per grid point (95 % Wilson intervals; s)", groups,
                    wide)
                render.show(out, table, wide)
        return EXIT_OK

    run(debug, body, as_json)


SIM_INITS = typing.get_args(Simulation.model_fields["init"].annotation)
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
    force: Annotated[bool, typer.Option(
        "--force", help="Replace the default folder's record even when it came from another "
                        "scenario file.")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Fly a receding-horizon episode: solve every cycle, trigger, override; write episode.json."""

    def body() -> int:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from avoidopt.scenario import for_episode, load_scenario

        if init is not None and init not in SIM_INITS:
            raise InputError([InputProblem("<command line>", "--init",
                                           f"must be one of {', '.join(SIM_INITS)}, "
                                           f"got {init!r}")])
        # bad input is answered before the solver stack loads; a terrain loaded for the
        # episode's flight, not one horizon's
        sc = for_episode(load_scenario(scenario))
        from avoidopt.records.io import default_folder, writable_folder

        # before the episode; the default folder is not another scenario file's
        folder = writable_folder(outdir or default_folder(sc.label, sc.source, "episode.json",
                                                          force))
        import avoidopt
        from avoidopt.control import simulate as run_episode
        from avoidopt.records.episode import build_episode_record, write_episode

        problem = avoidopt.compile(sc)
        warn(problem.scenario)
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
            render.show(out, render.episode_table(record, path))
        return EXIT_OK if record["safe"] else EXIT_NOT_OPTIMAL

    run(debug, body, as_json)
