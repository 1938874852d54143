"""Exclusion rows: every node and (between nodes) every chord outside every PV.

Dual form (problem P'): ``(p_i - c_j(t_i))^T y_ij - L_j * clearance >= 1`` with ``y_ij``
in the polar set; primal form (one 2-norm atom, nodes only): ``||H d||^2 >= (1 + L c)^2``.
The soft problem adds a slack to every row (penalised in the cost).
"""

from __future__ import annotations

import pyomo.environ as pyo

from avoidopt.ocp.data import OCPData

AXES = ("x", "y", "z")
_POSITION = {"x": "xc", "y": "yc", "z": "zc"}


def offset(m: pyo.ConcreteModel, data: OCPData, i: int, j: str, d: str):
    """Axis ``d`` of node ``i``'s offset from PV ``j``'s centre at the node's time (m)."""
    return m.x[i, _POSITION[d]] - (m.pv_center[j, d] + (i * data.dt_s) * m.pv_velocity[j, d])


def margin(m: pyo.ConcreteModel, j: str):
    """The clearance in gauge units: y in the polar set has |y| <= L."""
    return m.pv_lipschitz[j] * m.clearance_m


def slack(m: pyo.ConcreteModel, var, *idx):
    """The soft problem's slack of one row (0 in the hard problem)."""
    return var[idx] if m.is_soft else 0.0


def add_exclusions(m: pyo.ConcreteModel, data: OCPData) -> None:
    """Slack variables (soft problem), ``node_exclusion`` and ``segment_exclusion``."""
    m.is_soft = data.soft_penalty is not None
    m.s_node = pyo.Var(m.I if m.is_soft else [], m.J, bounds=(0.0, None), initialize=0.0)
    m.s_ray = pyo.Var(m.J if m.is_soft else [], bounds=(0.0, None), initialize=0.0)
    rows = {pv.name: pv.atoms[0].rows for pv in data.pvs}

    def node_exclusion(_, i, j):
        if j in m.J_primal:
            hd = [sum(m.pv_H[j, 0, r, d] * offset(m, data, i, j, d) for d in AXES)
                  for r in range(rows[j])]
            return (sum(h * h for h in hd) - (1.0 + margin(m, j)) ** 2
                    + slack(m, m.s_node, i, j) >= 0.0)
        return (sum(offset(m, data, i, j, d) * m.y[i, j, d] for d in m.polar_axes[j])
                - margin(m, j) + slack(m, m.s_node, i, j) >= 1.0)

    m.node_exclusion = pyo.Constraint(m.I, m.J, rule=node_exclusion)
    # between nodes: y_k also separates node k + 1, so the chord of interval k is outside;
    # the path strays from its chord by at most the sagitta and defect bounds, which the
    # clearance holds
    m.segment_exclusion = pyo.Constraint(
        m.K if data.between_nodes else [], m.J_dual,
        rule=lambda _, k, j: sum(offset(m, data, k + 1, j, d) * m.y[k, j, d]
                                 for d in m.polar_axes[j])
        - margin(m, j) + slack(m, m.s_node, k, j) >= 1.0)
