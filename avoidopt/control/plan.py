"""Plans and the flown path: what a solve gives the loop, and what the aircraft flew."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avoidopt.aircraft.simulate import fly
from avoidopt.nlp import Termination
from avoidopt.solution import Solution

EPS_S = 1e-9
"""Times (s) closer than this are one time."""


def samples(t0: float, t1: float, step: float) -> np.ndarray:
    """Times from ``t0`` to ``t1`` inclusive, ``step`` apart (the last one may be closer)."""
    n = max(1, int(np.ceil((t1 - t0) / step - 1e-9)))
    return np.minimum(t0 + step * np.arange(n + 1), t1)


def is_feasible(sol: Solution | None) -> bool:
    """Whether a solve produced a plan that can be flown."""
    return sol is not None and sol.is_feasible


def is_answer(sol: Solution) -> bool:
    """Whether a solve ended with a definite answer.

    A plan, the soft problem's converged least penetration, or Ipopt's converged local
    infeasibility of the hard problem.
    """
    return sol.termination.converged or sol.termination == Termination.INFEASIBLE


def depth(sol: Solution) -> float:
    """How far an answer is from a plan (0: a plan).

    The soft problem's least penetration (gauge); infinite for the hard problem's local
    infeasibility.
    """
    if sol.slack:
        return float(sol.safety.largest_slack)
    return 0.0 if is_feasible(sol) else np.inf


@dataclass
class Plan:
    """An avoidance plan on the scene's clock.

    Attributes:
        sol: The solve it comes from.
        nodes: Node states (N + 1, 6) flown: the solution's nodes when it is feasible
            (perfect tracking), else its inputs replayed on the true dynamics from its
            initial state.
    """

    sol: Solution
    nodes: np.ndarray

    @property
    def start_s(self) -> float:
        """Time of node 0 (s)."""
        return self.sol.t0_s

    @property
    def end_s(self) -> float:
        """Time of node N (s)."""
        return self.sol.t0_s + float(self.sol.t_s[-1])

    def node_before(self, t_s: float) -> int:
        """Index of the interval that holds ``t_s``."""
        dt = float(self.sol.t_s[1] - self.sol.t_s[0])
        return int(np.clip(np.floor((t_s - self.start_s) / dt + 1e-9), 0, len(self.sol.u) - 1))

    def input_at(self, t_s: float) -> np.ndarray:
        """Input (3,) flown at ``t_s``; the terminal input after the end."""
        if t_s >= self.end_s - EPS_S:
            return self.sol.u_f.copy()
        return self.sol.u[self.node_before(t_s)].copy()


def make_plan(sol: Solution, ac) -> Plan:
    """The plan flown from a solve (see :class:`Plan`)."""
    if is_feasible(sol):
        return Plan(sol, sol.x.copy())
    nodes = [sol.x[0]]
    for k, u in enumerate(sol.u):
        dt = float(sol.t_s[k + 1] - sol.t_s[k])
        nodes.append(fly(ac, nodes[-1], u, dt)[1][-1])
    return Plan(sol, np.array(nodes))


@dataclass
class Flown:
    """The path actually flown, sampled.

    Times (s), states (., 6), inputs (., 3), mode (``pilot`` or ``override``) and the
    distance (m) to the plan's path while the override flies (0 under perfect tracking,
    NaN while the pilot flies).
    """

    t: list[float] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    u: list[np.ndarray] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    tracking_error_m: list[float] = field(default_factory=list)

    def add(self, t: np.ndarray, x: np.ndarray, u: np.ndarray, mode: str,
            error_m: np.ndarray | None = None) -> None:
        """Append samples (``u``: one input, or one per sample).

        A first sample at the time of the last one recorded is skipped.
        """
        u = np.broadcast_to(np.asarray(u, float), (len(t), 3))
        err = np.full(len(t), np.nan) if error_m is None else np.asarray(error_m, float)
        for ti, xi, ui, ei in zip(t, x, u, err, strict=True):
            if self.t and ti <= self.t[-1] + EPS_S:
                continue
            self.t.append(float(ti))
            self.x.append(np.asarray(xi, float))
            self.u.append(np.array(ui))
            self.mode.append(mode)
            self.tracking_error_m.append(float(ei))

