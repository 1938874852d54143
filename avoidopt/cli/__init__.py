"""The ``avoidopt`` command line: parse, dispatch, map errors to exit codes.

What each command prints is :mod:`avoidopt.render`; the commands live in rooms by what
they work on (:mod:`~avoidopt.cli.scenario`, :mod:`~avoidopt.cli.experiments`,
:mod:`~avoidopt.cli.records`, :mod:`~avoidopt.cli.episodes`), their shared parts in
:mod:`~avoidopt.cli._app`. The library is imported inside each command, on purpose: a
bad argument is answered before Pyomo, CasADi and cyipopt load.
"""

from __future__ import annotations

import sys
from typing import Any

# importing a command module registers its commands
from avoidopt.cli import aircraft, episodes, experiments, records, scenario  # noqa: F401
from avoidopt.cli._app import EXIT_INPUT, EXIT_PIPE, app, closed_pipe, err

__all__ = ["app", "main"]

HELP_ORDER = ("solve", "validate", "show", "aircraft", "bench", "verify", "reproduce", "plot",
              "batch", "simulate")
"""The commands in the order ``--help`` lists them."""
app.registered_commands.sort(key=lambda c: HELP_ORDER.index(c.name or c.callback.__name__))


def _terminate(signum: int, _frame: Any) -> None:
    """SIGTERM or Ctrl-C: stop now, or just after the record being written is renamed.

    An exception would not do: raised inside an Ipopt callback, cyipopt would take it for a
    failed evaluation and the run would go on. Records are only ever renamed into place,
    so stopping between writes leaves every file whole and no temporary file behind.
    """
    import os

    from avoidopt.limits import run_signal_hooks
    from avoidopt.records import io

    code = 128 + signum
    err.print("interrupted" if signum == 2 else "terminated", markup=False)
    run_signal_hooks()  # a campaign's workers killed, their queues released
    if io.writing():
        io.defer_exit(code)
        return
    os._exit(code)


def install_signals() -> None:
    """SIGTERM and Ctrl-C end the process, even from inside Ipopt.

    :func:`_terminate`, and the system's default while Ipopt runs (a main thread spinning
    inside C never runs a Python handler).
    """
    import signal

    from avoidopt.limits import end_on_signals

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    end_on_signals()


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
    import warnings

    warnings.formatwarning = _one_line  # a warning is one line on the command line
    if sys.stderr is None:  # closed (2>&-): nowhere to say anything, but never a traceback
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115
    if sys.stdout is None:  # closed (>&-): every command's answer goes there
        err.print("error: standard output is closed: give the command somewhere to write "
                  "(a file, a pipe, /dev/null)", markup=False, highlight=False)
        os._exit(EXIT_INPUT)
    install_signals()
    from avoidopt.limits import MemoryLimitError, check_start

    try:
        check_start()
    except MemoryLimitError as exc:  # before OpenBLAS fails to start its threads
        err.print(f"out of memory: {exc}", markup=False)
        os._exit(3)
    try:
        app()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    else:
        code = 0
    from avoidopt.verify.service import discard

    discard()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:  # the reader of a pipe left before the last lines
            closed_pipe()
            code = code or EXIT_PIPE
        except (OSError, ValueError):
            pass
    logging.shutdown()
    os._exit(code)
