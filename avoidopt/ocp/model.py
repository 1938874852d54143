"""The Pyomo model of problem P' with terminal invariance (paper Sections II-III).

Components (``m`` is the model):

* sets ``m.I`` (nodes 0..N), ``m.K`` (intervals 0..N-1), ``m.S`` (states), ``m.C`` (inputs),
  ``m.D`` (x, y, z), ``m.J`` (PVs; ``m.J_round`` those kept in the gauge form), ``m.W``
  (PV, polar coordinate) pairs, ``m.GW`` (PV, coordinate, axis) where PV j's polar map G
  is nonzero, and (plain dicts)
  ``m.polar_pattern[j]`` (that pattern as a 3 x n boolean array) and ``m.polar_axes[j]``
  (the axes along which its duals can be nonzero);
* variables ``m.x[i, s]``, ``m.u[k, c]``, terminal input ``m.u_f[c]``, polar coordinates
  ``m.y_w[i, j, a]`` and ``m.eta_w[j, a]`` (with atom scales ``m.y_t``, ``m.eta_t`` for
  PVs of several atoms);
* expressions ``m.y[i, j, d]`` (the node duals y_ij in C_j°) and ``m.eta[j, d]``;
* mutable parameters ``m.x_init``, ``m.u_init``, ``m.x_ref``, ``m.u_ref``, ``m.pv_center``,
  ``m.pv_velocity``, ``m.pv_G`` (polar map, its nonzero entries: indexed by ``m.GW``),
  ``m.pv_H`` (atom rows), ``m.pv_lipschitz``
  (gauge Lipschitz constant, 1/m), ``m.pv_norm_floor`` (``eps_j`` of the smooth norm of the
  distance form, 1/m) and ``m.clearance_m`` (the one tightening of nodes, chords
  and terminal ray, :mod:`avoidopt.ocp.tightening`);
* constraints ``m.initial_state``, ``m.continuity``, ``m.input_rate``, ``m.gamma_rate``,
  ``m.node_exclusion``, ``m.segment_exclusion`` (between nodes), ``m.node_polar``,
  ``m.node_polar_box``, ``m.node_polar_total``,
  ``m.terminal_ray_offset``, ``m.terminal_ray_direction``, ``m.terminal_polar``,
  ``m.terminal_polar_box``, ``m.terminal_polar_total``, ``m.terminal_steady``;
* objective ``m.cost`` (Eq. 11).

:func:`build_model` runs one builder per part, each in the module that owns it:
sets, parameters and state/input variables here; polar coordinates and rows in
:mod:`~avoidopt.ocp.polar`; dynamics and rates in :mod:`~avoidopt.ocp.dynamics`; exclusions
in :mod:`~avoidopt.ocp.exclusion`; the terminal conditions in :mod:`~avoidopt.ocp.terminal`;
scaling and cost in :mod:`~avoidopt.ocp.cost`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.ocp.cost import add_cost, add_scaling
from avoidopt.ocp.data import OCPData
from avoidopt.ocp.dynamics import add_dynamics, add_rates
from avoidopt.ocp.envelope import Envelope, envelope
from avoidopt.ocp.exclusion import AXES, add_exclusions, norm_floor
from avoidopt.ocp.polar import (
    PolarLayout,
    add_node_polar,
    add_polar_variables,
    by_node,
    layout,
)
from avoidopt.ocp.terminal import add_terminal
from avoidopt.ocp.tightening import tightening
from avoidopt.shapes import TwoNormAtom


def _bound(v: float) -> float | None:
    return None if not np.isfinite(v) else float(v)


def build_model(data: OCPData, name: str = "avoidopt") -> pyo.ConcreteModel:
    """Build the Pyomo model for ``data``; parameters hold ``data``'s numbers.

    The builders run in a fixed order, which is the NLP's order of rows.
    """
    m = pyo.ConcreteModel(name=name)
    lay = {pv.name: layout(pv) for pv in data.pvs}
    add_sets(m, data, lay)
    add_parameters(m, data)
    add_variables(m, data)
    add_polar_variables(m, lay)
    add_dynamics(m, data)
    add_rates(m, data)
    add_exclusions(m, data)
    add_node_polar(m, lay)
    add_terminal(m, data, lay)
    add_scaling(m)
    add_cost(m, data)
    return m


def _primal(data: OCPData) -> set[str]:
    """PVs in the primal form: one 2-norm atom, nodes only (a chord needs a hyperplane)."""
    if data.exclusion != "primal" or data.between_nodes:
        return set()
    return {pv.name for pv in data.pvs
            if len(pv.atoms) == 1 and isinstance(pv.atoms[0], TwoNormAtom)}


def add_sets(m: pyo.ConcreteModel, data: OCPData, lay: dict[str, PolarLayout]) -> None:
    """Nodes, intervals, names, PVs (dual and primal), polar coordinates and atom rows."""
    m.I = pyo.RangeSet(0, data.N)
    m.K = pyo.RangeSet(0, data.N - 1)
    m.S = pyo.Set(initialize=STATE_NAMES, ordered=True)
    m.C = pyo.Set(initialize=INPUT_NAMES, ordered=True)
    m.D = pyo.Set(initialize=AXES, ordered=True)
    m.J = pyo.Set(initialize=[pv.name for pv in data.pvs], ordered=True)
    primal = _primal(data)
    m.J_dual = pyo.Set(initialize=[j for j in m.J if j not in primal], ordered=True)
    m.J_primal = pyo.Set(initialize=[j for j in m.J if j in primal], ordered=True)
    # round PVs keep the gauge form of the clearance (exact for them), the others the
    # distance form (avoidopt.ocp.exclusion)
    m.J_round = pyo.Set(initialize=[pv.name for pv in data.pvs if pv.gauge_is_distance],
                        ordered=True)
    m.W = pyo.Set(dimen=2, ordered=True,
                  initialize=[(j, a) for j in m.J for a in range(lay[j].size)])
    m.T = pyo.Set(dimen=2, ordered=True,
                  initialize=[(j, b.atom) for j in m.J if not lay[j].single
                              for b in lay[j].blocks])
    m.HR = pyo.Set(dimen=3, ordered=True,
                   initialize=[(pv.name, k, r) for pv in data.pvs
                               for k, a in enumerate(pv.atoms) for r in range(a.rows)])
    # where each PV's polar map G is nonzero: y = G w and eta have terms there only, the
    # rows sum over the axes with any, m.pv_G has entries there only (writing another
    # is an error, not a parameter the model ignores), and set_pv refuses a G nonzero
    # elsewhere
    m.polar_pattern = {j: lay[j].G != 0.0 for j in m.J}
    m.polar_axes = {j: tuple(d for n, d in enumerate(AXES) if m.polar_pattern[j][n].any())
                    for j in m.J}
    m.GW = pyo.Set(dimen=3, ordered=True, initialize=[
        (j, a, d) for j in m.J for n, d in enumerate(AXES)
        for a in np.flatnonzero(m.polar_pattern[j][n]).tolist()])
    # the (node, PV) pairs with rows: from each PV's first node on (ocp.reach), node-major
    m.first_row = {pv.name: data.first_row(k) for k, pv in enumerate(data.pvs)}
    m.IJ = pyo.Set(dimen=2, ordered=True, initialize=by_node(m, [(j,) for j in m.J]))
    m.KJ = pyo.Set(dimen=2, ordered=True, initialize=[
        (k, j) for k in range(data.N) for j in m.J_dual if k >= m.first_row[j]])


def add_parameters(m: pyo.ConcreteModel, data: OCPData) -> None:
    """Mutable parameters: re-solve with a new state, reference, PV or clearance, no rebuild."""
    m.dt_s = pyo.Param(initialize=data.dt_s)
    m.x_init = pyo.Param(m.S, mutable=True, initialize=dict(zip(STATE_NAMES, data.x0, strict=True)))
    m.u_init = pyo.Param(m.C, mutable=True, initialize=dict(zip(INPUT_NAMES, data.u0, strict=True)))
    m.x_ref = pyo.Param(m.I, m.S, mutable=True, initialize=0.0)
    m.u_ref = pyo.Param(m.K, m.C, mutable=True, initialize=0.0)
    m.pv_center = pyo.Param(m.J, m.D, mutable=True, initialize=0.0)
    m.pv_velocity = pyo.Param(m.J, m.D, mutable=True, initialize=0.0)
    m.pv_G = pyo.Param(m.GW, mutable=True, initialize=0.0)
    m.pv_H = pyo.Param(m.HR, m.D, mutable=True, initialize=0.0)
    m.pv_lipschitz = pyo.Param(m.J, mutable=True, initialize=0.0)
    m.pv_norm_floor = pyo.Param(m.J, mutable=True, initialize=0.0)
    # one tightening everywhere (set per solve from its envelope): nodes, chords and the
    # terminal ray keep the same clearance, so a shifted plan stays feasible
    m.clearance_m = pyo.Param(mutable=True, initialize=data.margin_m)
    for pv in data.pvs:
        set_pv(m, pv)


def add_variables(m: pyo.ConcreteModel, data: OCPData) -> None:
    """States ``x``, inputs ``u`` and the terminal input ``u_f``, with nominal bounds."""
    N = data.N

    def x_bounds(_, i, s):
        k = STATE_NAMES.index(s)
        lb, ub = (data.xN_lb, data.xN_ub) if i == N else (data.x_lb, data.x_ub)
        return _bound(lb[k]), _bound(ub[k])

    def u_bounds(_, *idx):
        k = INPUT_NAMES.index(idx[-1])
        return float(data.u_lb[k]), float(data.u_ub[k])

    m.x = pyo.Var(m.I, m.S, bounds=x_bounds)
    m.u = pyo.Var(m.K, m.C, bounds=u_bounds)
    m.u_f = pyo.Var(m.C, bounds=u_bounds)


def pv_values(m: pyo.ConcreteModel, pv) -> list[tuple[Any, tuple, float]]:
    """``(parameter, index, value)`` of every model parameter that describes ``pv``.

    Its centre, velocity, polar map ``G`` (the entries the model has), atom rows ``H``,
    Lipschitz constant and norm floor: what :func:`set_pv` writes, and what a solve's
    record says the PV was.

    Raises:
        ValueError: For a ``G`` with a nonzero where the model was built with an exact zero.
    """
    G = layout(pv).G
    built = m.polar_pattern[pv.name]
    if G.shape != built.shape or np.any((G != 0.0) & ~built):
        raise ValueError(f"PV {pv.name!r}: its polar map has nonzero entries where the model "
                         "was built with exact zeros; build a new model for this shape")
    j = pv.name
    out: list[tuple[Any, tuple, float]] = []
    for n, d in enumerate(AXES):
        out.append((m.pv_center, (j, d), float(pv.center[n])))
        out.append((m.pv_velocity, (j, d), float(pv.velocity[n])))
        out += [(m.pv_G, (j, a, d), float(G[n, a])) for a in np.flatnonzero(built[n]).tolist()]
        for k, atom in enumerate(pv.atoms):
            out += [(m.pv_H, (j, k, r, d), float(atom.H[r, n])) for r in range(atom.H.shape[0])]
    out.append((m.pv_lipschitz, (j,), float(pv.lipschitz)))
    out.append((m.pv_norm_floor, (j,), norm_floor(pv)))
    return out


def set_pv(m: pyo.ConcreteModel, pv) -> None:
    """Write a PV's centre, velocity and shape into the model's mutable parameters.

    The PV must have the same atom structure as the one the model was built with, and its
    polar map ``G`` no nonzero where the built one had an exact zero (the model has no
    term there: translating a PV keeps ``G``; rotating one may not). On a compiled
    problem use :meth:`avoidopt.AvoidanceProblem.set_pv`, which keeps the scene, the
    culling and the record in step.

    Raises:
        ValueError: For a ``G`` with a nonzero the model left out.
    """
    for param, idx, value in pv_values(m, pv):
        param[idx] = value


def changed_pv_parameters(m: pyo.ConcreteModel, pvs) -> list[str]:
    """Model parameters of ``pvs`` whose values are not the PVs' (changed by hand)."""
    bad = []
    for pv in pvs:
        for param, idx, value in pv_values(m, pv):
            held = param[idx].value
            if held != value:
                bad.append(f"{param.name}[{', '.join(map(repr, idx))}] = {held!r} "
                           f"(PV {pv.name!r} has {value!r})")
    return bad


def set_initial_condition(m: pyo.ConcreteModel, data: OCPData, x0: np.ndarray,
                          u0: np.ndarray, env: Envelope | None = None,
                          clearance_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Set x(t0), u(t0), the reference trajectory parameters, the bounds and the clearance.

    The bounds are ``env`` (default :func:`avoidopt.ocp.envelope.envelope` of x(t0), u(t0):
    the nominal ones, widened where x(t0) or u(t0) lies outside them); ``clearance_m``
    (default: the :func:`~avoidopt.ocp.tightening.tightening` of that envelope) is the
    tightening of every exclusion row. Returns the reference.
    """
    x0, u0 = np.asarray(x0, float), np.asarray(u0, float)
    env = envelope(data, x0, u0) if env is None else env
    xs = [m.x[i, s] for i in m.I for s in STATE_NAMES]
    us = [m.u[k, c] for k in m.K for c in INPUT_NAMES] + [m.u_f[c] for c in INPUT_NAMES]
    for v, lo, up in zip(xs, env.x_lb.ravel().tolist(), env.x_ub.ravel().tolist(), strict=True):
        v.setlb(_bound(lo))
        v.setub(_bound(up))
    # u_f takes the last row of the input envelope
    for v, lo, up in zip(us, env.u_lb.ravel().tolist(), env.u_ub.ravel().tolist(), strict=True):
        v.setlb(lo)
        v.setub(up)
    m.envelope_widened = env.widened
    if clearance_m is None:
        clearance_m = tightening(data.aircraft, data.dt_s, data.integrator, env, data.margin_m,
                                 data.between_nodes).clearance_m
    m.clearance_m.set_value(float(clearance_m))

    data = replace(data, x0=x0, u0=u0)
    x_ref, u_ref = data.reference()
    # the values are floats of the right shape: store them without Pyomo's per-entry
    # validation (12x faster; set_state is on every receding-horizon cycle)
    m.x_init.store_values(dict(zip(STATE_NAMES, data.x0.tolist(), strict=True)), check=False)
    m.u_init.store_values(dict(zip(INPUT_NAMES, data.u0.tolist(), strict=True)), check=False)
    m.x_ref.store_values({(i, s): float(x_ref[i, n]) for i in m.I
                          for n, s in enumerate(STATE_NAMES)}, check=False)
    m.u_ref.store_values({(k, c): float(u_ref[k, n]) for k in m.K
                          for n, c in enumerate(INPUT_NAMES)}, check=False)
    return x_ref, u_ref
