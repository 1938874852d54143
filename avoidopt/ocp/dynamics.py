"""Dynamics and rate limits of the transcription: Eqs. (6) and (8a)-(8c)."""

from __future__ import annotations

import pyomo.environ as pyo

from avoidopt.aircraft.backend import pyomo_backend
from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES, f, step
from avoidopt.ocp.data import OCPData

BACKEND = pyomo_backend()
"""The aircraft model's math on Pyomo expressions."""


def state(m: pyo.ConcreteModel, i: int) -> list:
    """The state variables of node ``i`` in :data:`STATE_NAMES` order."""
    return [m.x[i, s] for s in STATE_NAMES]


def add_dynamics(m: pyo.ConcreteModel, data: OCPData) -> None:
    """``initial_state`` and the multiple-shooting ``continuity`` rows, Eq. (6)."""
    ac = data.aircraft

    def rhs(x, u):
        return f(ac, x, u, BACKEND)

    m.initial_state = pyo.Constraint(m.S, rule=lambda _, s: m.x[0, s] == m.x_init[s])
    nxt = {k: step(rhs, state(m, k), [m.u[k, c] for c in INPUT_NAMES], data.dt_s,
                   data.integrator) for k in m.K}
    m.continuity = pyo.Constraint(
        m.K, m.S, rule=lambda _, k, s: m.x[k + 1, s] == nxt[k][STATE_NAMES.index(s)])


def add_rates(m: pyo.ConcreteModel, data: OCPData) -> None:
    """Input rates from u(t0) through u_f (= u_N), Eq. (8a)-(8b), and the gamma rate (8c)."""
    N, dt = data.N, data.dt_s
    m.I_u = pyo.RangeSet(0, N)

    def u_at(k, c):
        if k < 0:
            return m.u_init[c]
        return m.u_f[c] if k == N else m.u[k, c]

    def input_rate(_, k, c):
        r = float(data.u_rate[INPUT_NAMES.index(c)] * dt)
        return pyo.inequality(-r, u_at(k, c) - u_at(k - 1, c), r)

    m.input_rate = pyo.Constraint(m.I_u, m.C, rule=input_rate)
    rg = float(data.gamma_rate_rps * dt)
    m.gamma_rate = pyo.Constraint(
        m.K, rule=lambda _, k: pyo.inequality(-rg, m.x[k + 1, "gamma"] - m.x[k, "gamma"], rg))
