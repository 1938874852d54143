"""The paper's Fig. 12 (Section IV.B): reference against shift initialisation on an approach.

The paper flies towards four infinite cylinders and reports that at one state the
problem started from the reference fails (500 iterations, not converged) while the
shift chain, each solve started from the previous one shifted, solves. Here the
aircraft flies the reference (the pilot's input held, before any trigger) and at every
``cycle_s`` the problem of that state is solved three ways:

* ``reference``: the reference trajectory, duals zero (the paper's first case);
* ``zero``: every variable at zero;
* ``shift``: the chain's last feasible solution shifted to this state (the chain starts
  with the reference solve at t0 = 0; a failed link leaves the chain where it was).

Where one of them fails, the state gets a *witness* search: the backstop's escape and
the two turns as further guesses. A plan found by any of them (``plan_exists``) shows
that the state had a solution its failed guesses missed; none found leaves the question
open (``None``), the usual case once the trap has closed.

:func:`approach` gives the rows of one scenario; :func:`trap_map` sweeps the clearance
(``safety.margin_m``) and the chord rows; :func:`approach_row` sums an approach up as
one row of a campaign (``mode: approach``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from avoidopt.aircraft.simulate import fly
from avoidopt.guess import Escape, Shift, Turn
from avoidopt.problem import AvoidanceProblem
from avoidopt.scenario import Scenario, for_episode, load_scenario, scenario_with
from avoidopt.solution import Solution

PAPER_SETTINGS = {"N": 50, "tf_s": 20.0, "integrator": "rk2", "max_iter": 500,
                  "margin_m": 0.0, "between_nodes": False}
"""The paper's transcription and solver limit (Section IV): 50 intervals over 20 s, RK2,
500 Ipopt iterations; its PV constraint holds at the nodes only, with no clearance."""

GUESSES = ("reference", "zero", "shift")
"""The initialisations compared at every state."""

WITNESSES = (Escape(), Turn(-1), Turn(1))
"""Further guesses tried where one of :data:`GUESSES` fails, to show a plan exists."""


def _solve(problem: AvoidanceProblem, x: np.ndarray, u0: np.ndarray, t0: float,
           init: Any) -> Solution:
    return problem.solve(x0=x, u0=u0, init=init, t0_s=t0, soft_fallback=False)


def _witness(problem: AvoidanceProblem, x: np.ndarray, u0: np.ndarray,
             t0: float) -> Solution | None:
    """The first feasible solve of the :data:`WITNESSES`, or None."""
    for guess in WITNESSES:
        sol = _solve(problem, x, u0, t0, guess)
        if sol.is_feasible:
            return sol
    return None


@dataclass(frozen=True)
class State:
    """One state of the approach: its row, the guesses' solutions, the link shifted."""

    row: dict[str, Any]
    solutions: dict[str, Solution]
    link: Solution | None
    """The chain's solution the ``shift`` solve started from (None at the first state)."""


def states(problem: AvoidanceProblem, cycle_s: float = 1.2, t_max_s: float = 6.0,
           witnesses: bool = True, stop_when_closed: int = 0,
           progress: Callable[[str], None] | None = None) -> Iterator[State]:
    """The states ``k * cycle_s`` (s) of the reference up to ``t_max_s``, each solved.

    See :func:`approach` for the rows and the arguments; ``progress(text)`` is called as
    each state is done.
    """
    ac, x0, u0 = problem.scene.aircraft, problem.scene.x0, problem.scene.u0
    chain: Solution | None = None
    closed = 0
    for k in range(state_count(cycle_s, t_max_s)):
        t0 = round(k * cycle_s, 9)
        x = fly(ac, x0, u0, t0)[1][-1] if t0 > 0 else np.asarray(x0, float)
        sols = {"reference": _solve(problem, x, u0, t0, "reference"),
                "zero": _solve(problem, x, u0, t0, "zero")}
        sols["shift"] = (sols["reference"] if chain is None else
                         _solve(problem, x, u0, t0, Shift(chain, t0 - chain.t0_s)))
        row: dict[str, Any] = {"t0_s": t0, "x_m": float(x[0]),
                               "shift_from_s": None if chain is None else chain.t0_s}
        link = chain
        if sols["shift"].is_feasible:
            chain = sols["shift"]
        dist = {pv.name: float(pv.distance_lower_bound_m(x[:3])) for pv in problem.scene.pvs}
        nearest = min(dist, key=dist.__getitem__) if dist else None
        row.update(nearest_pv=nearest, clearance_m=dist.get(nearest))
        for g in GUESSES:
            s = sols[g]
            row.update({f"{g}_status": s.status, f"{g}_iterations": s.iterations,
                        f"{g}_s": s.timings["solve_s"], f"{g}_solved": s.is_feasible})
        solved = [g for g in GUESSES if sols[g].is_feasible]
        found = None if solved or not witnesses else _witness(problem, x, u0, t0)
        row["plan_exists"] = True if solved or found is not None else None
        row["witness"] = found.init if found is not None else None
        if progress is not None:
            progress(f"t0 = {t0:g} s")
        yield State(row, sols, link)
        closed = closed + 1 if row["plan_exists"] is None else 0
        if stop_when_closed and closed >= stop_when_closed:
            return


def approach(problem: AvoidanceProblem, cycle_s: float = 1.2, t_max_s: float = 6.0,
             witnesses: bool = True, stop_when_closed: int = 0) -> list[dict[str, Any]]:
    """One row per state ``k * cycle_s`` (s) of the reference, up to ``t_max_s``.

    Each row: ``t0_s``, ``x_m``, the nearest PV and a lower bound on its distance
    (``clearance_m``), each guess's ``<guess>_status``, ``<guess>_iterations``,
    ``<guess>_s`` (Ipopt wall time) and ``<guess>_solved`` (a feasible plan),
    ``shift_from_s`` (the chain link shifted), and ``plan_exists``: True when any solve
    of the state found a plan, None when none did (``witness`` names the witness that
    found one when only a witness did; ``witnesses=False`` tries none).
    ``stop_when_closed``: end after that many states in a row where nothing found a plan
    (0: never).
    """
    return [s.row for s in states(problem, cycle_s, t_max_s, witnesses, stop_when_closed)]


def first_shift_only(problem: AvoidanceProblem, cycle_s: float = 1.2,
                     t_max_s: float = 12.0, progress: Callable[[str], None] | None = None
                     ) -> tuple[list[dict[str, Any]], State | None]:
    """The approach's rows up to the first state where shift solved and reference did not.

    That state (the paper's Fig. 12) is returned with its solutions; None if there is
    none up to ``t_max_s`` (the rows then run to the end, or two states past closing).
    """
    rows = []
    for st in states(problem, cycle_s, t_max_s, stop_when_closed=2, progress=progress):
        rows.append(st.row)
        if st.row["shift_solved"] and not st.row["reference_solved"]:
            return rows, st
    return rows, None


def setting(scenario: Scenario | str, margin_m: float | None = None,
            between_nodes: bool | None = None) -> Scenario:
    """``scenario`` with its clearance (m) and chord rows set where given."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    safety: dict[str, Any] = {}
    if margin_m is not None:
        safety["margin_m"] = margin_m
    if between_nodes is not None:
        safety["between_nodes"] = between_nodes
    return scenario_with(sc, {"safety": safety}) if safety else sc


MAP_MARGINS_M = (0.0, 12.0, 23.8)
"""The clearances (m) :func:`trap_map` sweeps: the paper's, half of ours, ours."""
MAP_CHORDS = (False, True)
"""The path between the nodes unchecked (the paper) and checked (avoidopt)."""


def trap_map(scenario: Scenario | str = "four-cylinders-trap",
             margins_m: tuple[float, ...] = MAP_MARGINS_M,
             between_nodes: tuple[bool, ...] = MAP_CHORDS, cycle_s: float = 1.2,
             t_max_s: float = 6.0,
             progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """:func:`approach` at every clearance (m) and chord setting: the sweep's map.

    ``progress(text)`` is called as each state of each setting is done.
    """
    rows = []
    for chords in between_nodes:
        for m in margins_m:
            # a terrain's cells for the approach's states and their horizons
            problem = AvoidanceProblem(for_episode(setting(scenario, m, chords), t_max_s))
            tick = None if progress is None else (
                lambda text, m=m, chords=chords: progress(
                    f"{m:g} m, chords {'yes' if chords else 'no'}, {text}"))
            for st in states(problem, cycle_s, t_max_s, progress=tick):
                rows.append({"margin_m": m, "between_nodes": chords, **st.row})
    return rows


def map_states(cycle_s: float, t_max_s: float) -> int:
    """How many states :func:`trap_map` solves (for a progress bar)."""
    return len(MAP_MARGINS_M) * len(MAP_CHORDS) * state_count(cycle_s, t_max_s)


def state_count(cycle_s: float, t_max_s: float) -> int:
    """How many states ``k * cycle_s`` (s) lie in [0, ``t_max_s``]."""
    return int(np.floor(t_max_s / cycle_s + 1e-9)) + 1


def disagreements(rows: list[dict[str, Any]]) -> dict[str, int]:
    """States where one guess solved and another did not, counted by kind.

    ``shift_only``: shift solved, reference did not (the paper's Fig. 12);
    ``reference_only``: the reverse; ``zero_only``: zero solved and neither of the others;
    ``all``: all three solved; ``none``: none did; ``none_with_plan``: none did, and a
    witness found a plan.
    """
    out = dict.fromkeys(("states", "all", "shift_only", "reference_only", "zero_only",
                         "none", "none_with_plan"), 0)
    for r in rows:
        ref, shift, zero = r["reference_solved"], r["shift_solved"], r["zero_solved"]
        out["states"] += 1
        out["all"] += ref and shift and zero
        out["shift_only"] += shift and not ref
        out["reference_only"] += ref and not shift
        out["zero_only"] += zero and not ref and not shift
        none = not (ref or shift or zero)
        out["none"] += none
        out["none_with_plan"] += none and r["plan_exists"] is True
    return out


def title(rows: list[dict[str, Any]]) -> str:
    """What the rows show, in one line (never what the paper claims)."""
    d = disagreements(rows)
    return (f"Fig. 12 approach, {d['states']} states: all three guesses solve {d['all']}, "
            f"none {d['none']}; shift solves where reference fails at {d['shift_only']}, "
            f"the reverse at {d['reference_only']}")


def approach_row(sc: Scenario, cycle_s: float = 1.2, t_max_s: float = 12.0,
                 stop_when_closed: int = 2) -> dict[str, Any]:
    """One trap's approach summed up: a campaign row (``mode: approach``).

    The :func:`disagreements` counts; the first state (s) each guess fails at (None:
    never, among the states flown); the first state where shift solved and reference
    did not (``shift_only_at_s``), with reference's status there, and the same for the
    reverse. The approach ends ``stop_when_closed`` states after the trap has closed
    (nothing found a plan).
    """
    rows = approach(AvoidanceProblem(sc), cycle_s, t_max_s, stop_when_closed=stop_when_closed)
    d = disagreements(rows)
    first = {f"{g}_fails_at_s": next((r["t0_s"] for r in rows if not r[f"{g}_solved"]), None)
             for g in GUESSES}
    only = next((r for r in rows if r["shift_solved"] and not r["reference_solved"]), None)
    rev = next((r for r in rows if r["reference_solved"] and not r["shift_solved"]), None)
    return {"status": "shift_only" if d["shift_only"] else
            "reference_only" if d["reference_only"] else "agree",
            **d, **first,
            "shift_only_at_s": None if only is None else only["t0_s"],
            "reference_status_there": None if only is None else only["reference_status"],
            "reference_only_at_s": None if rev is None else rev["t0_s"],
            "shift_status_there": None if rev is None else rev["shift_status"],
            "iterations_max": max(r[f"{g}_iterations"] for r in rows for g in GUESSES)}


MAP_SCENARIO = "four-cylinders-trap"
"""The trap :func:`trap_map` sweeps by default (the hand-made one of the README)."""

FIG12_SCENARIO = "fig12"
"""The Fig. 12 scenario ``reproduce fig12`` flies by default."""


def settings(sc: Scenario) -> list[dict[str, Any]]:
    """The settings that matter to Fig. 12, the paper's beside the scenario's."""
    from avoidopt.ocp.data import clearance_margin_m

    here = {"N": sc.horizon.N, "tf_s": sc.horizon.tf_s, "integrator": sc.horizon.integrator,
            "max_iter": sc.solver.ipopt.get("max_iter", 500),
            "margin_m": round(clearance_margin_m(sc), 3),
            "between_nodes": sc.safety.between_nodes}
    return [{"setting": k, "paper": v, "here": here[k]} for k, v in PAPER_SETTINGS.items()]


@dataclass(frozen=True)
class Fig12:
    """What ``reproduce fig12`` found: the approach's rows and the state that shows it."""

    scenario: Scenario
    rows: list[dict[str, Any]]
    state: State | None
    """The first state where the shift chain solved and the reference did not, or None."""
    scene: Any
    margin_m: float
    """The clearance (m) the model kept."""

    @property
    def title(self) -> str:
        """What the rows show (:func:`title`)."""
        return title(self.rows)

    @property
    def finding(self) -> str:
        """The answer in a sentence or two."""
        if self.state is None:
            return (f"{self.scenario.label}: no state of the approach (to "
                    f"{self.rows[-1]['t0_s']:g} s) where the shift chain solved and the "
                    "reference did not; nothing drawn. Across a family of traps, see "
                    "scenarios/campaigns/trap-approaches.yaml.")
        r = self.state.row
        return (f"{self.scenario.label}: at t0 = {r['t0_s']:g} s the solve from the reference "
                f"ended {r['reference_status']} after {r['reference_iterations']} iterations "
                f"(zero: {r['zero_status']}, {r['zero_iterations']}); from the shift of the "
                f"chain's solution at {r['shift_from_s']:g} s it solved in "
                f"{r['shift_iterations']} iterations.")

    def to_json(self) -> dict[str, Any]:
        """The report as plain data (``--json``)."""
        return {"scenario": self.scenario.label, "title": self.title, "rows": self.rows,
                "settings": settings(self.scenario), "finding": self.finding,
                "shows_fig12": self.state is not None}

    def figure(self, path: str | None = None) -> Any:
        """The paper's figure of :attr:`state` (saved to ``path`` if given); None without one."""
        if self.state is None:
            return None
        from avoidopt.plot.fig12 import plot_fig12

        return plot_fig12(self.scene, self.state.row["t0_s"], self.state.solutions,
                          self.state.link, self.margin_m, path)


def reproduce(sc: Scenario | str = FIG12_SCENARIO, cycle_s: float = 1.2,
              t_max_s: float = 12.0, paper: bool = False,
              progress: Callable[[str], None] | None = None) -> Fig12:
    """Fly the approach of ``sc`` to its first state where only the shift chain solved.

    ``paper``: with the paper's PV constraint instead of the scenario's (a point mass, at
    the nodes only: :data:`PAPER_SETTINGS`).
    """
    from avoidopt.ocp.data import clearance_margin_m

    sc = setting(sc, PAPER_SETTINGS["margin_m"], PAPER_SETTINGS["between_nodes"]) if paper \
        else setting(sc)
    problem = AvoidanceProblem(for_episode(sc, t_max_s))  # the approach's terrain too
    rows, st = first_shift_only(problem, cycle_s, t_max_s, progress)
    return Fig12(sc, rows, st, problem.scene, clearance_margin_m(sc))
