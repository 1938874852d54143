"""Exclusion rows: every node and (between nodes) every chord outside every PV.

The clearance ``m`` (m, :mod:`avoidopt.ocp.tightening`) is kept as a distance.

**Inequality.** Let ``C`` be a PV with centre ``c`` and ``y`` a point of the polar set of
``C - c``, so ``y.(x - c) <= 1`` for every ``x`` in ``C``. If ``p`` satisfies

    y.(p - c) - 1 >= m * n(y),    n(y) >= |y|,                             (D)

then ``dist(p, C) >= m``.

*Proof.* For ``x`` in ``C``, ``y.(p - x) = y.(p - c) - y.(x - c) >= y.(p - c) - 1 >=
m |y|``; by Cauchy-Schwarz ``|y| |p - x| >= y.(p - x)``, so ``|p - x| >= m`` (``y != 0``
is forced by (D) when ``m >= 0``: at ``y = 0`` the left side is -1). The plane
``y.(x - c) = 1`` separates ``p`` from ``C``, and for the ``y`` that supports ``C`` at
the point nearest ``p``, ``(y.(p - c) - 1) / |y| = dist(p, C)``: (D) is exact.

``n(y)`` is the smooth stand-in ``sqrt(|y|^2 + eps_j^2)`` (never smaller than ``|y|``, so
never weaker) with ``eps_j`` = :data:`NORM_FLOOR` times the smallest ``|y|`` on the
polar boundary, ``1 / R_j`` (``R_j`` the PV's bounding radius; ``L_j`` for an unbounded
PV). The best ``y`` of a node near the PV lies on the polar boundary, where ``|y| >= 1 / R_j``
(its plane touches ``C`` within ``R_j`` of ``c``), so for a bounded PV the row asks at
most ``m * NORM_FLOOR^2 / 2`` more than ``m``.

**Rows.** With ``p_i`` the node, ``c_j(t_i)`` the PV's centre at the node's time:

* node ``(p_i - c_j(t_i)).y_ij - 1 >= m n(y_ij)``;
* chord (between nodes): ``y_ij`` also satisfies (D) at node ``i + 1``, and (D) is linear in
  ``p``, so every point of the chord of interval ``i`` (relative to the PV) keeps ``m``;
* terminal ray (:mod:`avoidopt.ocp.terminal`): (D) for ``eta_j`` at ``p_N`` with
  ``(v_N - v_j).eta_j >= 0``, so ``p_N + beta (v_N - v_j)`` keeps ``m`` for every ``beta >= 0``.

**Round PVs** (one 2-norm atom with ``H H^T = s^2 I``: a ball, a round infinite cylinder;
:attr:`~avoidopt.shapes.CanonicalPV.gauge_is_distance`) keep the paper's gauge form
``(p - c).y - L_j m >= 1``. Since ``|y| <= L_j`` on the polar set, it implies (D), and it
is equal to (D) where ``|y| = L_j``, on the polar boundary, where the best ``y`` is: the
same exact clearance without the norm.

The primal form (``exclusion: primal``, one 2-norm atom, nodes only) is
``||H d||^2 >= (1 + L m)^2``: exact for a round atom, conservative for an ellipsoid.
The soft problem adds a slack (gauge units) to every row, penalised in the cost.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pyomo.environ as pyo

from avoidopt.ocp.data import OCPData
from avoidopt.shapes import CanonicalPV

AXES = ("x", "y", "z")
_POSITION = {"x": "xc", "y": "yc", "z": "zc"}
NORM_FLOOR = 0.01
"""``eps_j`` of the smooth norm ``sqrt(|y|^2 + eps_j^2)``, relative to ``1 / R_j``."""


def norm_floor(pv: CanonicalPV) -> float:
    """``eps_j`` (1/m): :data:`NORM_FLOOR` over the PV's bounding radius (or times ``L``)."""
    scale = 1.0 / pv.radius_m if np.isfinite(pv.radius_m) and pv.radius_m > 0 else pv.lipschitz
    return NORM_FLOOR * scale


def offset(m: pyo.ConcreteModel, data: OCPData, i: int, j: str, d: str):
    """Axis ``d`` of node ``i``'s offset from PV ``j``'s centre at the node's time (m)."""
    return m.x[i, _POSITION[d]] - (m.pv_center[j, d] + (i * data.dt_s) * m.pv_velocity[j, d])


def keeps_clearance(m: pyo.ConcreteModel, j: str, separation: Any, dual: Mapping[str, Any],
                    slack: Any = 0.0):
    """The row ``separation - 1 + slack >= m n(dual)`` (or its round-PV gauge form).

    Args:
        m: The model.
        j: The PV.
        separation: ``(p - c_j) . dual`` (dimensionless).
        dual: The dual's axes (its nonzero ones, ``m.polar_axes[j]``), 1/m.
        slack: The soft problem's slack (gauge units; 0 in the hard problem).
    """
    if j in m.J_round:
        return separation - m.pv_lipschitz[j] * m.clearance_m + slack >= 1.0
    n = pyo.sqrt(sum(v * v for v in dual.values()) + m.pv_norm_floor[j] ** 2)
    return separation - 1.0 - m.clearance_m * n + slack >= 0.0


def node_dual(m: pyo.ConcreteModel, i: int, j: str) -> dict[str, Any]:
    """Node ``i``'s dual for PV ``j`` on its nonzero axes."""
    return {d: m.y[i, j, d] for d in m.polar_axes[j]}


def separation(m: pyo.ConcreteModel, data: OCPData, i: int, j: str, dual: Mapping[str, Any]):
    """``(p_i - c_j(t_i)) . dual``."""
    return sum(offset(m, data, i, j, d) * v for d, v in dual.items())


def slack(m: pyo.ConcreteModel, var, *idx):
    """The soft problem's slack of one row (0 in the hard problem)."""
    return var[idx] if m.is_soft else 0.0


def add_exclusions(m: pyo.ConcreteModel, data: OCPData) -> None:
    """Slack variables (soft problem), ``node_exclusion`` and ``segment_exclusion``."""
    m.is_soft = data.soft_penalty is not None
    m.s_node = pyo.Var(m.IJ if m.is_soft else [], bounds=(0.0, None), initialize=0.0)
    m.s_ray = pyo.Var(m.J if m.is_soft else [], bounds=(0.0, None), initialize=0.0)
    rows = {pv.name: pv.atoms[0].rows for pv in data.pvs}

    def node_exclusion(_, i, j):
        if j in m.J_primal:
            hd = [sum(m.pv_H[j, 0, r, d] * offset(m, data, i, j, d) for d in AXES)
                  for r in range(rows[j])]
            return (sum(h * h for h in hd) - (1.0 + m.pv_lipschitz[j] * m.clearance_m) ** 2
                    + slack(m, m.s_node, i, j) >= 0.0)
        y = node_dual(m, i, j)
        return keeps_clearance(m, j, separation(m, data, i, j, y), y, slack(m, m.s_node, i, j))

    m.node_exclusion = pyo.Constraint(m.IJ, rule=node_exclusion)

    # between nodes: y_k also separates node k + 1, so the chord of interval k is outside;
    # the path strays from its chord by at most the sagitta and defect bounds, which the
    # clearance holds
    def segment_exclusion(_, k, j):
        y = node_dual(m, k, j)
        return keeps_clearance(m, j, separation(m, data, k + 1, j, y), y,
                               slack(m, m.s_node, k, j))

    m.segment_exclusion = pyo.Constraint(m.KJ if data.between_nodes else [],
                                         rule=segment_exclusion)
