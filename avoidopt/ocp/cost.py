"""The cost (Eq. 11) and the scaling Ipopt sees."""

from __future__ import annotations

import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.ocp.data import OCPData

STATE_SCALE = {"xc": 1e-3, "yc": 1e-3, "zc": 1e-3, "V": 1e-2}
"""Positions in km and airspeed in hm/s inside Ipopt (the paper's units for positions)."""


def add_scaling(m: pyo.ConcreteModel) -> None:
    """Pyomo's ``scaling_factor`` suffix on positions, airspeed and their dynamics rows."""
    m.scaling_factor = pyo.Suffix(direction=pyo.Suffix.EXPORT)
    for i in m.I:
        for s, factor in STATE_SCALE.items():
            m.scaling_factor[m.x[i, s]] = factor
    for s, factor in STATE_SCALE.items():
        m.scaling_factor[m.initial_state[s]] = factor
        for k in m.K:
            m.scaling_factor[m.continuity[k, s]] = factor


def add_cost(m: pyo.ConcreteModel, data: OCPData) -> None:
    """``cost``: weighted deviations from the reference, plus the soft problem's penalty."""
    N = data.N
    unit = dict(zip(STATE_NAMES, data.x_unit, strict=True))
    Q = dict(zip(STATE_NAMES, data.Q, strict=True))
    P = dict(zip(STATE_NAMES, data.P, strict=True))
    R = dict(zip(INPUT_NAMES, data.R, strict=True))

    def dx2(i, s):
        return ((m.x[i, s] - m.x_ref[i, s]) / unit[s]) ** 2

    penalty = 0
    if data.soft_penalty is not None:
        penalty = data.soft_penalty * (sum(m.s_node.values()) + sum(m.s_ray.values()))
    m.cost = pyo.Objective(
        expr=sum(Q[s] * dx2(i, s) for i in m.K for s in STATE_NAMES if Q[s])
        + sum(R[c] * (m.u[k, c] - m.u_ref[k, c]) ** 2 for k in m.K for c in INPUT_NAMES if R[c])
        + sum(P[s] * dx2(N, s) for s in STATE_NAMES if P[s])
        + penalty,
        sense=pyo.minimize,
    )
