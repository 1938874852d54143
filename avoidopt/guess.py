"""Initial guesses, one type each; :func:`as_guess` reads the scenario's ``init`` spelling.

* :class:`Reference`: the reference trajectory, duals at zero (the default);
* :class:`Separating`: the reference with the duals that separate its nodes best;
* :class:`Zero`: every variable at zero;
* :class:`Turn`: the reference with the bank rolled to one side at the rate limit;
* :class:`Escape`: the backstop's best escape manoeuvre, flown from x(t0), with the duals
  that separate its nodes (a first guess that already goes round what is ahead);
* :class:`Detour`: the cheapest offset of the reference path that clears every PV
  (:mod:`avoidopt.detour`), with the duals that separate its nodes;
* :class:`FromRecord`: the trajectory of a ``result.json`` record;
* :class:`Warm`: a previous :class:`~avoidopt.solution.Solution` of the same NLP, with its
  multipliers (a primal-dual warm start);
* :class:`Shift`: a previous solution shifted forward by the time elapsed since it
  (paper Section III.B), optionally with its multipliers.

:func:`avoidopt.records.guess.as_guess` reads the spellings a scenario's ``init`` allows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avoidopt.solution import Solution


@dataclass(frozen=True)
class Reference:
    """The reference trajectory (x(t0) with u(t0) held), duals at zero."""

    label = "reference"


@dataclass(frozen=True)
class Separating:
    """The reference trajectory with the duals that separate its nodes best (opt-in).

    Each node dual starts at half the polar point that separates the node (or, with
    chords, the chord's midpoint) from the PV (:func:`avoidopt.ocp.initial.apply_separating_duals`).
    """

    label = "separating"


@dataclass(frozen=True)
class Zero:
    """Every decision variable at zero (Ipopt pushes it inside the bounds)."""

    label = "zero"


@dataclass(frozen=True)
class Turn:
    """The reference with the bank rolled to ``side`` (+1 right, -1 left) times mu_max."""

    side: int

    def __post_init__(self) -> None:
        if self.side not in (-1, 1):
            raise ValueError(f"turn side must be +1 or -1, got {self.side!r}")

    @property
    def label(self) -> str:
        """``turn:1`` or ``turn:-1``."""
        return f"turn:{self.side}"


@dataclass(frozen=True)
class Escape:
    """The backstop's best escape from x(t0) (:mod:`avoidopt.control.backstop`), separating duals.

    Every escape of the library is flown from the state with the aircraft's own equations
    and checked against every PV of the scene; the one that clears by the most (with none
    clearing, the one of least penetration) is the guess, its duals the polar points that
    separate its nodes and chords. A solve's ``init`` names the escape: ``escape:slow-right``.
    """

    label = "escape"


@dataclass(frozen=True)
class Detour:
    """The cheapest clear offset of the reference path (:mod:`avoidopt.detour`).

    A few hundred sideways and vertical offsets of the reference's nodes are checked
    against every PV near them; of those that clear, the one of least cost (Eq. 11) is the
    guess, its duals the polar points that separate its nodes and chords; with none, the
    reference. A solve's ``init`` names it: ``detour:step:+60:+27`` (shape, metres left,
    metres up at the horizon's end).
    """

    label = "detour"


@dataclass(frozen=True)
class FromRecord:
    """A trajectory read from a result record (:func:`avoidopt.records.read_guess`).

    Attributes:
        x: States (N + 1, 6), SI and rad.
        u: Inputs (N, 3).
        u_f: Terminal input (3,).
        source: Where it came from (a path, or ``result``).
    """

    x: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    u_f: np.ndarray = field(repr=False)
    source: str = "result"

    @property
    def label(self) -> str:
        """``result:<source>``."""
        return f"result:{self.source}"


@dataclass(frozen=True)
class Warm:
    """A previous solution of the same compiled NLP: its point and its multipliers."""

    solution: Solution
    label = "solution"


@dataclass(frozen=True)
class Shift:
    """A previous :class:`Solution` shifted forward by ``elapsed_s`` seconds.

    Attributes:
        solution: A solution of the same compiled problem.
        elapsed_s: Time since that solution's t0 (s); rounded to whole intervals.
        duals: Also start Ipopt from the solution's multipliers, shifted the same way.
    """

    solution: Solution
    elapsed_s: float
    duals: bool = False
    by_name: dict[str, float] | None = None
    """The solution's values by variable name, to start a model of another structure
    that names its variables alike (the soft twin; its extra slacks start at zero)."""

    def steps(self, dt_s: float) -> int:
        """Whole intervals elapsed."""
        return round(self.elapsed_s / dt_s)

    @property
    def label(self) -> str:
        """``shift`` or ``shift-duals`` (a solve's ``init`` adds the intervals: ``shift:3``)."""
        return "shift-duals" if self.duals else "shift"


Guess = Reference | Separating | Zero | Turn | Escape | Detour | FromRecord | Warm | Shift
"""Any initial guess."""
