"""Exceptions, one per pipeline stage.

Every user-facing error carries the problems it found as :class:`Problem` records
(file, key path, line, message) so that the CLI can print them all at once, one per line.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One problem in a user input.

    Attributes:
        file: Path of the file the problem is in (or ``"<input>"``).
        path: Dotted key path inside the file, e.g. ``prohibited_volumes[2].radius_m``.
        message: What is wrong, in one sentence.
        line: 1-based line number in the file, when known.
    """

    file: str
    path: str
    message: str
    line: int | None = None

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        key = f" {self.path}:" if self.path else ""
        text = f"{where}:{key} {self.message}"
        # one line whatever the input held: control characters shown escaped
        return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


class AvoidoptError(Exception):
    """Base of all avoidopt errors."""


class InputError(AvoidoptError):
    """Bad user input (exit code 2). Holds every problem found."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))

    def __reduce__(self) -> tuple:
        # pickled with its problems, not its message: it crosses process boundaries
        # (campaign workers, the benchmarks' fresh processes) whole
        return (type(self), (self.problems,))


class ScenarioError(InputError):
    """A scenario file that cannot be read or does not validate."""


class AircraftError(InputError):
    """An aircraft data file that cannot be read or does not validate."""


class ShapeError(AvoidoptError, ValueError):
    """A prohibited-volume shape that cannot be lowered to the canonical form."""


class CompileError(AvoidoptError):
    """A Pyomo expression the NLP compiler does not know how to translate."""


class ModelChangedError(AvoidoptError):
    """A change to a compiled problem's Pyomo model that avoidopt cannot carry out."""


class CampaignError(AvoidoptError):
    """A campaign run that cannot go on.

    No scheduler or worker answered, or its first cases all failed the same way (the rest
    would too).
    """
