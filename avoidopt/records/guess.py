"""Initial guesses from their names and from result records."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.errors import Problem, ScenarioError
from avoidopt.guess import (
    Detour,
    Escape,
    FromRecord,
    Guess,
    Reference,
    Separating,
    Shift,
    Turn,
    Warm,
    Zero,
)
from avoidopt.solution import Solution

NAMED: dict[str, Guess] = {"reference": Reference(), "separating": Separating(),
                           "zero": Zero(), "turn:1": Turn(1), "turn:-1": Turn(-1),
                           "escape": Escape(), "detour": Detour()}
"""The guesses a scenario's ``init`` names by a word (the schema's ``INIT_NAMES``)."""


def read_guess(record: dict[str, Any] | str | Path, label: str | None = None) -> FromRecord:
    """The trajectory of a result record, or of the ``result.json`` at a path.

    Raises:
        ScenarioError: The file cannot be read or is not a result record.
    """
    if not isinstance(record, dict):
        label = str(record)
        try:
            record = json.loads(Path(record).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ScenarioError([Problem(label, "init", f"cannot read result: {exc}")]) \
                from None
    label = label or "result"
    try:
        traj = record["trajectory"]
        x = np.column_stack([traj[s] for s in STATE_NAMES])
        u = np.column_stack([traj[c] for c in INPUT_NAMES])[:-1]
        u_f = np.asarray(record["terminal_input"], float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(
            [Problem(label, "trajectory", f"not a result record: {exc}")]) from None
    return FromRecord(x, u, u_f, label)


def looks_like_path(init: str) -> bool:
    """Whether ``init`` reads as a record's path (a misspelt guess name does not)."""
    return "/" in init or init.endswith(".json") or Path(init).exists()


def as_guess(init: Any, source: str | Path | None = None) -> Guess:
    """The guess ``init`` names.

    That is a guess, a :class:`~avoidopt.solution.Solution` (a warm start),
    ``reference``, ``separating``, ``zero``, ``turn:1``, ``turn:-1``, ``escape``, ``detour``,
    a result record
    (dict) or the path of one (relative to the folder of ``source``, the scenario file).
    """
    if isinstance(init, Reference | Separating | Zero | Turn | Escape | Detour | FromRecord | Warm
                  | Shift):
        return init
    if isinstance(init, Solution):
        return Warm(init)
    if isinstance(init, str) and init in NAMED:
        return NAMED[init]
    if isinstance(init, dict):
        return read_guess(init)
    path = Path(init)
    if not path.is_absolute() and source is not None and Path(source).is_file():
        path = Path(source).parent / path
    if isinstance(init, str) and not path.exists() and not looks_like_path(init):
        raise ScenarioError([Problem(str(source or "<input>"), "init", f"unknown guess "
                                     f"{init!r}: one of {', '.join(NAMED)}, or the path of a "
                                     "result.json")])
    return read_guess(path)
