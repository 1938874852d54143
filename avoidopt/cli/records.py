"""Commands on records: ``verify`` (the independent certificate) and ``plot``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from avoidopt import render
from avoidopt.cli._app import (
    EXIT_NOT_OPTIMAL,
    EXIT_OK,
    AsJson,
    Debug,
    app,
    check_figure_path,
    out,
    read_record,
    run,
)
from avoidopt.errors import InputError
from avoidopt.errors import Problem as InputProblem
from avoidopt.render_verify import verify_table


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
        record = read_record(record_file, scenario_option=True)  # before cvxpy loads
        from avoidopt.verify import certify, check_episode

        episode = record.get("kind") == "episode"
        try:
            cert = (check_episode(record, scenario=scenario) if episode
                    else certify(record, scenario=scenario))
        except (AttributeError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError([InputProblem(label, "", f"not a complete "
                                           f"{'episode' if episode else 'result'} record "
                                           f"({type(exc).__name__}: {exc})")]) from None
        if as_json:
            print(json.dumps({"file": label, "passed": cert["passed"], "certificate": cert},
                             indent=1))
        else:
            render.show(out, verify_table(label, cert, episode))
        return EXIT_OK if cert["passed"] else EXIT_NOT_OPTIMAL

    run(debug, body, as_json)


@app.command()
def plot(
    record_file: Annotated[Path, typer.Argument(help="A result.json or episode.json, or a "
                                                     "campaign's results.parquet, or the "
                                                     "folder holding one.")],
    output: Annotated[Path | None, typer.Option("-o", "--output",
                                                help="Image file (default: figure.png beside "
                                                     "the record).")] = None,
    by: Annotated[str, typer.Option(help="Campaign figures: the grid field to group "
                                         "episodes by.")] = "simulation.init",
    debug: Debug = False,
) -> None:
    """Draw the paper-style figure of a record, or an encounter campaign's figure."""

    def body() -> int:
        nonlocal record_file
        if output is not None:  # before anything is read or drawn
            check_figure_path(output, "-o")
        if record_file.is_dir():  # a solve's, an episode's or a campaign's folder
            held = [record_file / n for n in ("results.parquet", "episode.json", "result.json")
                    if (record_file / n).is_file()]
            if not held:
                raise InputError([InputProblem(str(record_file), "", "a folder with no "
                                               "results.parquet, episode.json or result.json")])
            record_file = held[0]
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
        record = read_record(record_file)  # read before matplotlib loads
        from avoidopt.plot import plot_record

        path = output or record_file.with_name("figure.png")
        try:
            plot_record(record, path)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError([InputProblem(str(record_file), "", f"not a complete record "
                                           f"({type(exc).__name__}: {exc})")]) from None
        out.print(f"wrote {path}", markup=False, highlight=False)
        return EXIT_OK

    run(debug, body)

