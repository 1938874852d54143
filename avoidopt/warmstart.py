"""Primal-dual warm starts: a previous solution's multipliers, as they are or shifted."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from avoidopt.guess import Shift, Warm
from avoidopt.nlp import CompiledNLP
from avoidopt.ocp.initial import apply_shift_of, shift_plan, shift_sources, shift_values
from avoidopt.solution import Solution

WARM_START_OPTIONS: dict[str, str | float] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_bound_frac": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_slack_bound_frac": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_init": 1e-4,
}
"""Ipopt options for a primal-dual warm start from a previous solution of the same problem."""

SHIFTED_WARM_START_OPTIONS: dict[str, str | float] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-2,
    "warm_start_bound_frac": 1e-2,
    "warm_start_slack_bound_push": 1e-2,
    "warm_start_slack_bound_frac": 1e-2,
    "warm_start_mult_bound_push": 1e-2,
    "mu_init": 1e-2,
}
"""Ipopt options for a warm start from a solution shifted to a later state (``shift-duals``).

A shifted point is not the new problem's optimum, so it starts further from the bounds
and at a larger barrier than :data:`WARM_START_OPTIONS`. On 30 episodes of the trap
campaign (600 cycles), the shifted start converged in 563 cycles of 570 with these, 553
with 1e-3 and 526 with the exact warm start's 1e-6 (and mu_init 1e-4); the cycles' solve
p50 / p95 went 0.103 / 0.472 s -> 0.096 / 0.239 s, iterations p50 18 -> 16. Plain
``shift`` on the same episodes: 569 of 570, 0.083 / 0.192 s, 14 iterations."""

Multipliers = tuple[np.ndarray, np.ndarray, np.ndarray]
"""``(mult_g, mult_x_L, mult_x_U)`` in the NLP's order."""


def same_nlp(nlp: CompiledNLP, sol: Solution) -> bool:
    """Whether ``sol`` solved an NLP of ``nlp``'s structure (its point fits ``nlp``)."""
    return bool(nlp.key) and sol.nlp_key == nlp.key and sol.ipopt.x.shape == (nlp.n,)


def multipliers(nlp: CompiledNLP, sol: Solution) -> Multipliers | None:
    """The multipliers of ``sol`` if it solved an NLP of ``nlp``'s structure, else None."""
    if not same_nlp(nlp, sol):
        return None
    r = sol.ipopt
    return r.mult_g, r.mult_x_L, r.mult_x_U


def shifted_multipliers(model, nlp: CompiledNLP, sol: Solution, steps: int) -> Multipliers | None:
    """Multipliers of ``sol`` moved forward by ``steps`` nodes (the last entry past the end).

    Where each entry comes from is found once per NLP and shift: over the 24,756
    variables and 11,637 rows of the district's model (issue 45) that took 0.55 s of
    every shifted cycle's solve.
    """
    warm = multipliers(nlp, sol)
    if warm is None:
        return None
    mult_g, zl, zu = warm
    rows, cols = _memo(nlp, ("shift", steps), lambda: (
        shift_sources(model, nlp.constraints, steps), shift_sources(model, nlp.variables, steps)))
    return (shift_values(model, nlp.constraints, mult_g, steps, rows),
            shift_values(model, nlp.variables, zl, steps, cols),
            shift_values(model, nlp.variables, zu, steps, cols))


def shift_primal(model, data: Any, nlp: CompiledNLP, x: np.ndarray, steps: int) -> None:
    """The shift start (:func:`~avoidopt.ocp.initial.apply_shift`) from a point ``x`` of ``nlp``.

    Where it reads and writes is found once per NLP and shift.
    """
    plan = _memo(nlp, ("primal shift", steps), lambda: shift_plan(model, nlp.variables, steps))
    apply_shift_of(model, data, nlp.variables, x, steps, plan)


_T = TypeVar("_T")
_PER_NLP: dict[int, tuple[CompiledNLP, dict[Any, Any]]] = {}
_MEMO_LOCK = threading.Lock()
"""Per NLP (by identity): structures found once (each slot's entries, a shift's sources)."""


def _memo(nlp: CompiledNLP, key: Any, build: Callable[[], _T]) -> _T:
    """``build()`` for ``nlp`` and ``key``, found once while ``nlp`` is among the newest four."""
    with _MEMO_LOCK:  # a Dask worker flies episodes in threads
        hit = _PER_NLP.get(id(nlp))
        if hit is None or hit[0] is not nlp:
            if len(_PER_NLP) >= 4:  # the hard and soft NLPs in use, and a few before them
                _PER_NLP.pop(next(iter(_PER_NLP)))
            hit = _PER_NLP[id(nlp)] = (nlp, {})
    found = hit[1].get(key)
    if found is None:
        found = hit[1][key] = build()
    return found


def _slot_entries(nlp: CompiledNLP) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Positions of the rows and the variables indexed by each slot (``slot<k>``) of ``nlp``."""

    def by_slot(items: list) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for n, item in enumerate(items):
            idx = item.index()
            for k in idx if isinstance(idx, tuple) else (idx,):
                if isinstance(k, str) and k.startswith("slot"):
                    out.setdefault(k, []).append(n)
        return out

    def build() -> dict[str, tuple[np.ndarray, np.ndarray]]:
        rows, cols = by_slot(nlp.constraints), by_slot(nlp.variables)
        return {k: (np.array(rows.get(k, []), dtype=int), np.array(cols.get(k, []), dtype=int))
                for k in set(rows) | set(cols)}

    return _memo(nlp, "slots", build)


def without_slots(nlp: CompiledNLP, warm: Multipliers, slots: set[str]) -> Multipliers:
    """``warm`` with the multipliers of the rows and variables of ``slots`` at zero.

    A slot that holds another PV than in the solution the multipliers come from
    (:mod:`avoidopt.ocp.slots`): they were the other PV's. Its primal start is its
    separating duals (:meth:`~avoidopt.problem.AvoidanceProblem.initialise`).
    """
    if not slots:
        return warm
    entries = _slot_entries(nlp)
    mult_g, zl, zu = (np.array(a, dtype=float) for a in warm)
    for k in slots:
        rows, cols = entries.get(k, (np.zeros(0, int), np.zeros(0, int)))
        mult_g[rows] = 0.0
        zl[cols] = 0.0
        zu[cols] = 0.0
    return mult_g, zl, zu


def warm_start(problem: Any, guess: Any, applied: bool
               ) -> tuple[Multipliers | None, dict[str, str | float]]:
    """The multipliers a hard solve from ``guess`` starts from, and their Ipopt options.

    A :class:`~avoidopt.guess.Warm` guess's as they are, a :class:`~avoidopt.guess.Shift`
    guess's with ``duals`` shifted (:data:`SHIFTED_WARM_START_OPTIONS`), the slots that
    hold another PV now left out; None where the guess was not ``applied`` (it fell back
    to the reference) or has none.
    """
    warm, options = None, WARM_START_OPTIONS
    if applied and isinstance(guess, Warm):
        warm = multipliers(problem.nlp, guess.solution)
    elif applied and isinstance(guess, Shift) and guess.duals:
        warm = shifted_multipliers(problem.model, problem.nlp, guess.solution,
                                   guess.steps(problem.data.dt_s))
        options = SHIFTED_WARM_START_OPTIONS
    if warm is not None:
        warm = without_slots(problem.nlp, warm, {pv.name for pv in
                                                 problem._moved_slots(guess.solution)})
    return warm, options
