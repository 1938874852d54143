"""The command line's shared parts: the Typer app, consoles, exit codes, error mapping."""

from __future__ import annotations

import json
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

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


def run(debug: bool, body: Callable[[], int]) -> None:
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


def warn(scenario: Any) -> None:
    """Print the scenario's warnings, one line each, on stderr."""
    for w in scenario.warnings:
        err.print(f"warning: {w}", markup=False, highlight=False)


def read_record(path: Path) -> dict[str, Any]:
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

