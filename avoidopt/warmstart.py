"""Primal-dual warm starts: a previous solution's multipliers, as they are or shifted."""

from __future__ import annotations

import numpy as np

from avoidopt.nlp import CompiledNLP
from avoidopt.ocp.initial import shift_values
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
    """Multipliers of ``sol`` moved forward by ``steps`` nodes (zero past the end)."""
    warm = multipliers(nlp, sol)
    if warm is None:
        return None
    mult_g, zl, zu = warm
    return (shift_values(model, nlp.constraints, mult_g, steps),
            shift_values(model, nlp.variables, zl, steps),
            shift_values(model, nlp.variables, zu, steps))
