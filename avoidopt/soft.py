"""The soft fallback: when no safe plan exists, the least-bad manoeuvre.

The soft problem has a slack on every exclusion row and an exact L1 penalty on them in
the cost; its solution is the plan of least penetration the solver finds. It is recorded
as ``no_safe_plan`` (status ``infeasible``) whenever a slack is above
:data:`~avoidopt.solution.SLACK_TOL`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Protocol

from avoidopt.guess import Guess, Reference, Turn, Zero
from avoidopt.solution import Solution


class SoftProblem(Protocol):
    """A compiled soft problem whose state is set.

    An :class:`~avoidopt.problem.AvoidanceProblem` with ``soft=True``.
    """

    def solve(self, *, init: Any, options: dict[str, Any] | None,
              soft_fallback: bool) -> Solution:
        """Solve it from ``init``."""
        ...

SOFT_GUESSES: tuple[Guess, ...] = (Zero(), Reference(), Turn(1), Turn(-1))
"""The soft problem's starts, in order: from the reference (deep inside) the penalised
problem stalls (72 iterations from zero, 500+ from the reference, 500 m from a tower);
head-on at a symmetric PV both stall on the saddle: then turns either way."""


def solve_soft(sub: SoftProblem, options: dict[str, Any] | None, why: str,
               inside: tuple[str, ...], hard: Solution | None = None) -> Solution:
    """Solve the soft problem ``sub`` (its state already set) from :data:`SOFT_GUESSES`.

    ``why`` says why no safe plan was found; ``hard`` is the failed hard solve, if any.
    """
    for guess in SOFT_GUESSES:
        sol = sub.solve(init=guess, options=options, soft_fallback=False)
        if sol.termination.converged:
            break
    sol.inside = inside
    if sol.termination.converged and not sol.safety.safe:
        worst = sol.safety.largest_slack
        sol.safety = replace(sol.safety, reason=why)
        sol.message = (f"no safe plan ({why}): least penetration found by the soft "
                       f"problem, largest slack {worst:.3g}; Ipopt: {sol.message}")
    else:
        sol.message = f"soft problem ({why}): {sol.message}"
    if hard is not None:
        sol.timings["hard_solve_s"] = hard.timings["solve_s"]
        sol.timings["hard_iterations"] = float(hard.iterations)
    return sol
