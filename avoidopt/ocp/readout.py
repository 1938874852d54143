"""Read a solved model back into arrays: trajectory, node and terminal duals, slacks."""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES


def trajectory(m: pyo.ConcreteModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x`` (N + 1, 6), ``u`` (N, 3) and ``u_f`` (3,) of the model's current values."""
    x = np.array([[pyo.value(m.x[i, s]) for s in STATE_NAMES] for i in m.I])
    u = np.array([[pyo.value(m.u[k, c]) for c in INPUT_NAMES] for k in m.K])
    u_f = np.array([pyo.value(m.u_f[c]) for c in INPUT_NAMES])
    return x, u, u_f


def duals(m: pyo.ConcreteModel) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Node duals ``y`` per dual-form PV, (N + 1, 3) in 1/m, and terminal duals ``eta`` (3,).

    Before a PV's first row (:mod:`avoidopt.ocp.reach`) the model has no dual: ``y`` is
    0 there, which separates nothing (those nodes are out of the PV's reach instead).

    ``y = G w`` from the polar coordinates, without evaluating Pyomo expressions (that
    took 10 % of a hemisphere solve).
    """
    G = {j: np.zeros((sum(1 for jj, _ in m.W if jj == j), len(m.D))) for j in m.J}
    axis = {d: n for n, d in enumerate(m.D)}
    for (j, a, d), g in m.pv_G.items():  # the nonzero entries; the rest are exact zeros
        G[j][a, axis[d]] = g.value
    first = getattr(m, "first_row", {})
    y = {j: np.array([[m.y_w[i, j, a].value if i >= first.get(j, 0) else 0.0
                       for a in range(len(G[j]))] for i in m.I]) @ G[j]
         for j in m.J_dual}
    eta = {j: np.array([m.eta_w[j, a].value for a in range(len(G[j]))]) @ G[j] for j in m.J}
    return y, eta


def slacks(m: pyo.ConcreteModel) -> dict[str, float] | None:
    """Largest exclusion slack per PV (gauge units) of the soft problem; None if hard."""
    if not m.is_soft:
        return None
    worst = {j: pyo.value(m.s_ray[j]) for j in m.J}
    for (_, j), v in m.s_node.items():
        worst[j] = max(worst[j], pyo.value(v))
    return worst
