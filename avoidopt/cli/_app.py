"""The command line's shared parts: the Typer app, consoles, exit codes, error mapping."""

from __future__ import annotations

import contextlib
import errno
import json
import sys
import time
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
STARTED = time.perf_counter()
"""When the command line's modules were imported (s, ``time.perf_counter``): the start of
a command's wall time as reported (the interpreter's own start, ~0.1 s, comes before)."""

def _version(value: bool) -> None:
    if value:
        from avoidopt._version import __version__

        print(f"avoidopt {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="Print avoidopt's version and exit.")] = False) -> None:
    """Aircraft avoidance trajectories by online optimisation."""


Debug = Annotated[bool, typer.Option("--debug", help="Show tracebacks.")]
AsJson = Annotated[bool, typer.Option("--json", help="Print a JSON summary on stdout.")]
ScenarioArg = Annotated[str, typer.Argument(help="Scenario YAML file or built-in name.")]


EXIT_PIPE = 141
"""Exit code when stdout's reader went away (``| head``): 128 + SIGPIPE, as a shell's."""
OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})
"""Errors writing output that are the machine's state, not a bug: one line, exit 2."""


def closed_pipe() -> None:
    """Stdout's reader is gone: send the rest to /dev/null (no second error at exit)."""
    import os

    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _json_error(problems: list[str], code: int) -> None:
    """The error as JSON on stdout, for ``--json`` (its one-line form stays on stderr)."""
    print(json.dumps({"error": problems, "exit_code": code}, indent=1))


def run(debug: bool, body: Callable[[], int], as_json: bool = False) -> None:
    """Run a command body, mapping errors to one-line messages and exit codes.

    With ``as_json`` an error is also printed as JSON on stdout (``{"error": [...]}``).
    """
    try:
        code = body()
    except InputError as exc:
        for problem in exc.problems:
            err.print(f"error: {problem}", markup=False, highlight=False)
        if as_json:
            _json_error([str(p) for p in exc.problems], EXIT_INPUT)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INPUT) from None
    except AvoidoptError as exc:
        err.print(f"error: {exc}", markup=False, highlight=False)
        if as_json:
            _json_error([str(exc)], EXIT_INPUT)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INPUT) from None
    except MemoryError as exc:  # the limit checked before Ipopt, or Python's own
        err.print(f"out of memory: {str(exc) or 'an allocation failed'}", markup=False)
        raise typer.Exit(EXIT_INTERNAL) from None
    except KeyboardInterrupt:
        err.print("interrupted", markup=False)
        if debug:
            traceback.print_exc()
        raise typer.Exit(130) from None
    except BrokenPipeError:  # `avoidopt ... | head`: the reader has what it wanted
        closed_pipe()
        raise typer.Exit(EXIT_PIPE) from None
    except OSError as exc:
        if exc.errno not in OUTPUT_ERRNOS:
            _internal(exc, debug, as_json)
        # a full disk or device, a read-only one: where the output went, not a bug
        where = exc.filename or "standard output"
        err.print(f"error: cannot write {where}: {exc.strerror}", markup=False,
                  highlight=False)
        if debug:
            traceback.print_exc()
        raise typer.Exit(EXIT_INPUT) from None
    except Exception as exc:  # a bug: say so briefly, trace under --debug
        _internal(exc, debug, as_json)
    raise typer.Exit(code)


def _internal(exc: BaseException, debug: bool, as_json: bool) -> None:
    """A bug: said briefly (traced under ``--debug``); exit 3."""
    message = f"{type(exc).__name__}: {exc}"
    err.print(f"internal error: {message} (rerun with --debug for a traceback)",
              markup=False, highlight=False)
    if as_json:
        _json_error([f"internal error: {message}"], EXIT_INTERNAL)
    if debug:
        traceback.print_exc()
    raise typer.Exit(EXIT_INTERNAL) from None


def warn(scenario: Any) -> None:
    """Print the scenario's warnings, one line each, on stderr."""
    for w in scenario.warnings:
        err.print(f"warning: {w}", markup=False, highlight=False)


def read_record(path: Path, scenario_option: bool = False) -> dict[str, Any]:
    """A JSON record, or an input error naming the file (and saying so of a scenario).

    ``scenario_option``: the command also takes a scenario with ``--scenario`` (verify).
    """
    if path.suffix.lower() in (".yaml", ".yml"):
        raise InputError([InputProblem(str(path), "", "a scenario, not a record: solve it "
                                       f"(avoidopt solve {path}) and give the result.json "
                                       "it writes" + (", or give the scenario with "
                                                      "--scenario beside a record"
                                                      if scenario_option else ""))])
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


@contextlib.contextmanager
def progress(what: str, total: int | None, as_json: bool = False):
    """A bar on stderr for long work (on a terminal, not with ``--json``): yields ``step(text)``.

    Each call counts one piece of ``total`` done (None: a count with no end), ``text``
    saying which; the bar shows the rate and, with a total, the time left.
    """
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[last]}"), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=err, transient=True,
                  disable=as_json or not err.is_terminal) as bar:
        task = bar.add_task(what, total=total, last="")
        yield lambda text="": bar.update(task, advance=1, last=text)


def check_figure_path(path: Path, option: str) -> None:
    """Check a figure's path before anything is drawn (an input error naming ``option``).

    Its folder must exist, and its suffix must be a format matplotlib writes.
    """
    if not path.parent.is_dir():
        raise InputError([InputProblem("<command line>", option, f"{path.parent}: no such "
                                       "folder")])
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    if path.suffix.lstrip(".").lower() not in kinds:
        raise InputError([InputProblem("<command line>", option, f"{path.name}: give a "
                                       f"file name ending in one of "
                                       f"{', '.join('.' + k for k in sorted(kinds))}")])

