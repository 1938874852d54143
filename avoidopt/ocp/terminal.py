"""Terminal invariance: the ray condition (Prop. 1) and steady flight (Eq. 21).

The end state flies on along ``p_N + beta v_N``; ``eta_j`` in PV j's polar set separates
the whole ray from the PV, with the same clearance (a distance) as every node: row (D) of
:mod:`avoidopt.ocp.exclusion` at ``p_N`` and ``(v_N - v_j).eta_j >= 0``.
"""

from __future__ import annotations

import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES, f
from avoidopt.ocp.data import OCPData
from avoidopt.ocp.dynamics import BACKEND, state
from avoidopt.ocp.exclusion import keeps_clearance, separation, slack
from avoidopt.ocp.polar import PolarLayout, add_terminal_polar

STEADY = ("gamma", "chi", "V")
"""States whose rate is zero in steady straight flight."""


def add_terminal(m: pyo.ConcreteModel, data: OCPData, lay: dict[str, PolarLayout]) -> None:
    """``terminal_ray_offset``, ``terminal_ray_direction``, the polar rows of eta, steady flight."""
    N = data.N

    def ray_offset(_, j):
        eta = {d: m.eta[j, d] for d in m.polar_axes[j]}
        return keeps_clearance(m, j, separation(m, data, N, j, eta), eta, slack(m, m.s_ray, j))

    m.terminal_ray_offset = pyo.Constraint(m.J, rule=ray_offset)
    gam, chi, V = m.x[N, "gamma"], m.x[N, "chi"], m.x[N, "V"]
    v_N = {"x": V * pyo.cos(gam) * pyo.cos(chi), "y": V * pyo.cos(gam) * pyo.sin(chi),
           "z": V * pyo.sin(gam)}
    m.terminal_ray_direction = pyo.Constraint(
        m.J, rule=lambda _, j: sum((v_N[d] - m.pv_velocity[j, d]) * m.eta[j, d]
                                   for d in m.polar_axes[j]) >= 0.0)
    add_terminal_polar(m, lay)
    f_N = f(data.aircraft, state(m, N), [m.u_f[c] for c in INPUT_NAMES], BACKEND)
    m.terminal_steady = pyo.Constraint(
        STEADY, rule=lambda _, s: f_N[STATE_NAMES.index(s)] == 0.0)
