"""The Pyomo model of problem P' with terminal invariance (paper Sections II-III).

Components (``m`` is the model):

* sets ``m.I`` (nodes 0..N), ``m.K`` (intervals 0..N-1), ``m.S`` (states), ``m.C`` (inputs),
  ``m.D`` (x, y, z), ``m.J`` (PVs), ``m.W`` (PV, polar coordinate) pairs;
* variables ``m.x[i, s]``, ``m.u[k, c]``, terminal input ``m.u_f[c]``, polar coordinates
  ``m.y_w[i, j, a]`` and ``m.eta_w[j, a]`` (with atom scales ``m.y_t``, ``m.eta_t`` for
  PVs of several atoms);
* expressions ``m.y[i, j, d]`` (the node duals y_ij in C_j°) and ``m.eta[j, d]``;
* mutable parameters ``m.x_init``, ``m.u_init``, ``m.x_ref``, ``m.u_ref``, ``m.pv_center``,
  ``m.pv_velocity``, ``m.pv_G`` (polar map), ``m.pv_H`` (atom rows), ``m.pv_lipschitz``
  (gauge Lipschitz constant, 1/m) and ``m.clearance_m`` (the one tightening of nodes, chords
  and terminal ray, :mod:`avoidopt.ocp.tightening`);
* constraints ``m.initial_state``, ``m.continuity``, ``m.input_rate``, ``m.gamma_rate``,
  ``m.node_exclusion``, ``m.segment_exclusion`` (between nodes), ``m.node_polar``,
  ``m.node_polar_box``, ``m.node_polar_total``,
  ``m.terminal_ray_offset``, ``m.terminal_ray_direction``, ``m.terminal_polar``,
  ``m.terminal_polar_box``, ``m.terminal_polar_total``, ``m.terminal_steady``;
* objective ``m.cost`` (Eq. 11).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.backend import pyomo_backend
from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES, f, step
from avoidopt.ocp.data import OCPData
from avoidopt.ocp.envelope import Envelope, envelope
from avoidopt.ocp.polar import AtomCoords, atom_coordinates
from avoidopt.ocp.tightening import tightening

_BK = pyomo_backend()
_AXES = ("x", "y", "z")
_STEADY = ("gamma", "chi", "V")


def _bound(v: float) -> float | None:
    return None if not np.isfinite(v) else float(v)


def build_model(data: OCPData, name: str = "avoidopt") -> pyo.ConcreteModel:
    """Build the Pyomo model for ``data``; parameters hold ``data``'s numbers."""
    m = pyo.ConcreteModel(name=name)
    N, dt = data.N, data.dt_s
    pvs = data.pvs
    m.I = pyo.RangeSet(0, N)
    m.K = pyo.RangeSet(0, N - 1)
    m.S = pyo.Set(initialize=STATE_NAMES, ordered=True)
    m.C = pyo.Set(initialize=INPUT_NAMES, ordered=True)
    m.D = pyo.Set(initialize=_AXES, ordered=True)
    m.J = pyo.Set(initialize=[pv.name for pv in pvs], ordered=True)

    coords: dict[str, list[AtomCoords]] = {}
    G: dict[str, np.ndarray] = {}
    for pv in pvs:
        coords[pv.name], G[pv.name] = atom_coordinates(pv)
    # the primal form has no hyperplane to carry to the next node: dual when between nodes
    primal = {pv.name for pv in pvs
              if data.exclusion == "primal" and not data.between_nodes
              and len(pv.atoms) == 1 and pv.atoms[0].norm == "2"}
    m.J_dual = pyo.Set(initialize=[pv.name for pv in pvs if pv.name not in primal], ordered=True)
    m.J_primal = pyo.Set(initialize=[pv.name for pv in pvs if pv.name in primal], ordered=True)
    m.W = pyo.Set(dimen=2, ordered=True,
                  initialize=[(j, a) for j in m.J for a in range(G[j].shape[1])])
    multi = [(pv.name, b.atom) for pv in pvs for b in coords[pv.name] if len(pv.atoms) > 1]
    m.T = pyo.Set(dimen=2, ordered=True, initialize=multi)
    rows = [(pv.name, k, r) for pv in pvs for k, a in enumerate(pv.atoms)
            for r in range(a.H.shape[0])]
    m.HR = pyo.Set(dimen=3, ordered=True, initialize=rows)

    # ---- parameters (mutable: re-solve without rebuilding) ----
    m.dt_s = pyo.Param(initialize=dt)
    m.x_init = pyo.Param(m.S, mutable=True, initialize=dict(zip(STATE_NAMES, data.x0, strict=True)))
    m.u_init = pyo.Param(m.C, mutable=True, initialize=dict(zip(INPUT_NAMES, data.u0, strict=True)))
    m.x_ref = pyo.Param(m.I, m.S, mutable=True, initialize=0.0)
    m.u_ref = pyo.Param(m.K, m.C, mutable=True, initialize=0.0)
    m.pv_center = pyo.Param(m.J, m.D, mutable=True, initialize=0.0)
    m.pv_velocity = pyo.Param(m.J, m.D, mutable=True, initialize=0.0)
    m.pv_G = pyo.Param(m.W, m.D, mutable=True, initialize=0.0)
    m.pv_H = pyo.Param(m.HR, m.D, mutable=True, initialize=0.0)
    m.pv_lipschitz = pyo.Param(m.J, mutable=True, initialize=0.0)
    # one tightening everywhere (set per solve from its envelope): nodes, chords and the
    # terminal ray keep the same clearance, so a shifted plan stays feasible
    m.clearance_m = pyo.Param(mutable=True, initialize=data.margin_m)
    for pv in pvs:
        set_pv(m, pv)

    # ---- variables ----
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

    block_of = {(j, a): b for j in m.J for b in coords[j] for a in range(b.start, b.start + b.size)}
    single = {pv.name: len(pv.atoms) == 1 for pv in pvs}

    def w_bounds(_, *idx):
        j, a = idx[-2], idx[-1]
        b = block_of[(j, a)]
        if b.nonneg:
            return 0.0, None
        if b.kind == "linf" and single[j]:
            return -1.0, 1.0
        return None, None

    m.y_w = pyo.Var(m.I, [(j, a) for (j, a) in m.W if j in m.J_dual], bounds=w_bounds,
                    initialize=0.0)
    m.eta_w = pyo.Var(m.W, bounds=w_bounds, initialize=0.0)
    m.y_t = pyo.Var(m.I, [(j, k) for (j, k) in m.T if j in m.J_dual], bounds=(0.0, 1.0),
                    initialize=0.0)
    m.eta_t = pyo.Var(m.T, bounds=(0.0, 1.0), initialize=0.0)

    def _y(_, i, j, d):
        return sum(m.pv_G[j, a, d] * m.y_w[i, j, a] for a in range(G[j].shape[1]))

    def _eta(_, j, d):
        return sum(m.pv_G[j, a, d] * m.eta_w[j, a] for a in range(G[j].shape[1]))

    m.y = pyo.Expression(m.I, m.J_dual, m.D, rule=_y)
    m.eta = pyo.Expression(m.J, m.D, rule=_eta)

    # ---- dynamics and continuity, Eq. (6) ----
    ac = data.aircraft

    def rhs(x, u):
        return f(ac, x, u, _BK)

    def xv(i):
        return [m.x[i, s] for s in STATE_NAMES]

    def uv(k):
        return [m.u[k, c] for c in INPUT_NAMES]

    m.initial_state = pyo.Constraint(m.S, rule=lambda _, s: m.x[0, s] == m.x_init[s])
    nxt = {k: step(rhs, xv(k), uv(k), dt, data.integrator) for k in m.K}
    m.continuity = pyo.Constraint(
        m.K, m.S, rule=lambda _, k, s: m.x[k + 1, s] == nxt[k][STATE_NAMES.index(s)])

    # ---- rates, Eq. (8a)-(8c); u_f is u_N ----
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

    # ---- node exclusion, Eq. (10) / problem P' ----
    t_node = {i: i * dt for i in m.I}
    pvs_by_name = {pv.name: pv for pv in pvs}

    def offset(i, j, d):
        return m.x[i, "xc" if d == "x" else "yc" if d == "y" else "zc"] - (
            m.pv_center[j, d] + t_node[i] * m.pv_velocity[j, d])

    def margin(j, clearance):
        # gauge units: y in the polar set has |y| <= L, so this keeps `clearance` metres
        return m.pv_lipschitz[j] * clearance

    # the soft problem: slack on every exclusion, an exact L1 penalty in the cost
    soft = data.soft_penalty is not None
    m.s_node = pyo.Var(m.I if soft else [], m.J, bounds=(0.0, None), initialize=0.0)
    m.s_ray = pyo.Var(m.J if soft else [], bounds=(0.0, None), initialize=0.0)

    def slack(var, *idx):
        return var[idx] if soft else 0.0

    def node_exclusion(_, i, j):
        if j in m.J_primal:
            hd = [sum(m.pv_H[j, 0, r, d] * offset(i, j, d) for d in _AXES)
                  for r in range(len(pvs_by_name[j].atoms[0].H))]
            return (sum(h * h for h in hd) - (1.0 + margin(j, m.clearance_m)) ** 2
                    + slack(m.s_node, i, j) >= 0.0)
        return (sum(offset(i, j, d) * m.y[i, j, d] for d in _AXES)
                - margin(j, m.clearance_m) + slack(m.s_node, i, j) >= 1.0)

    m.node_exclusion = pyo.Constraint(m.I, m.J, rule=node_exclusion)
    # between nodes: y_k also separates node k + 1, so the chord of interval k is outside;
    # the path strays from its chord by at most the sagitta and defect bounds, which the
    # clearance holds
    m.segment_exclusion = pyo.Constraint(
        m.K if data.between_nodes else [], m.J_dual,
        rule=lambda _, k, j: sum(offset(k + 1, j, d) * m.y[k, j, d] for d in _AXES)
        - margin(j, m.clearance_m) + slack(m.s_node, k, j) >= 1.0)

    polar_atoms = [(j, b.atom) for j in m.J for b in coords[j] if b.kind != "linf"]
    box_coords = [(j, a) for j in m.J for b in coords[j] if b.kind == "linf" and not single[j]
                  for a in range(b.start, b.start + b.size)]

    def polar_rule(w, t, j, k):
        b = next(bb for bb in coords[j] if bb.atom == k)
        scale = 1.0 if single[j] else t(j, k)
        idx = range(b.start, b.start + b.size)
        if b.kind == "l2":
            return sum(w(j, a) ** 2 for a in idx) <= (1.0 if single[j] else scale ** 2)
        if b.kind in ("l1", "simplex"):
            return sum(w(j, a) for a in idx) <= scale
        # lq on the nonnegative split coordinates, written |w|^q: defined (and with a zero
        # first derivative at 0) also for the tiny negative values of Ipopt's bound relaxation
        return sum(abs(w(j, a)) ** b.q for a in idx) <= scale ** b.q

    def atom_of(j, a):
        return block_of[(j, a)].atom

    m.node_polar = pyo.Constraint(
        m.I, [(j, k) for (j, k) in polar_atoms if j in m.J_dual],
        rule=lambda _, i, j, k: polar_rule(lambda jj, a: m.y_w[i, jj, a],
                                           lambda jj, kk: m.y_t[i, jj, kk], j, k))
    m.SIGN = pyo.Set(initialize=(-1, 1))
    m.node_polar_box = pyo.Constraint(
        m.I, [(j, a) for (j, a) in box_coords if j in m.J_dual], m.SIGN,
        rule=lambda _, i, j, a, s: s * m.y_w[i, j, a] <= m.y_t[i, j, atom_of(j, a)])
    multi_dual = [j for j in m.J_dual if not single[j]]
    m.node_polar_total = pyo.Constraint(
        m.I, multi_dual,
        rule=lambda _, i, j: sum(m.y_t[i, j, k] for k in range(len(pvs_by_name[j].atoms))) <= 1.0)

    # ---- terminal invariance: ray condition (Prop. 1) and steady flight (Eq. 21) ----
    m.terminal_ray_offset = pyo.Constraint(
        m.J, rule=lambda _, j: sum(offset(N, j, d) * m.eta[j, d] for d in _AXES)
        - margin(j, m.clearance_m) + slack(m.s_ray, j) >= 1.0)
    gam, chi, V = m.x[N, "gamma"], m.x[N, "chi"], m.x[N, "V"]
    v_N = {"x": V * pyo.cos(gam) * pyo.cos(chi), "y": V * pyo.cos(gam) * pyo.sin(chi),
           "z": V * pyo.sin(gam)}
    m.terminal_ray_direction = pyo.Constraint(
        m.J, rule=lambda _, j: sum((v_N[d] - m.pv_velocity[j, d]) * m.eta[j, d]
                                   for d in _AXES) >= 0.0)
    m.terminal_polar = pyo.Constraint(
        polar_atoms, rule=lambda _, j, k: polar_rule(lambda jj, a: m.eta_w[jj, a],
                                                     lambda jj, kk: m.eta_t[jj, kk], j, k))
    m.terminal_polar_box = pyo.Constraint(
        box_coords, m.SIGN,
        rule=lambda _, j, a, s: s * m.eta_w[j, a] <= m.eta_t[j, atom_of(j, a)])
    m.terminal_polar_total = pyo.Constraint(
        [j for j in m.J if not single[j]],
        rule=lambda _, j: sum(m.eta_t[j, k] for k in range(len(pvs_by_name[j].atoms))) <= 1.0)
    f_N = f(ac, xv(N), [m.u_f[c] for c in INPUT_NAMES], _BK)
    m.terminal_steady = pyo.Constraint(
        _STEADY, rule=lambda _, s: f_N[STATE_NAMES.index(s)] == 0.0)

    # ---- scaling (Pyomo's scaling_factor suffix, read by the NLP layer) ----
    # positions in km and airspeed in hm/s inside Ipopt: the paper's units for positions;
    # 34 -> 13 iterations on hemisphere (avoidopt bench, 2026-12-13)
    m.scaling_factor = pyo.Suffix(direction=pyo.Suffix.EXPORT)
    state_scale = {"xc": 1e-3, "yc": 1e-3, "zc": 1e-3, "V": 1e-2}
    for i in m.I:
        for s, factor in state_scale.items():
            m.scaling_factor[m.x[i, s]] = factor
    for s, factor in state_scale.items():
        m.scaling_factor[m.initial_state[s]] = factor
        for k in m.K:
            m.scaling_factor[m.continuity[k, s]] = factor

    # ---- cost, Eq. (11) ----
    unit = dict(zip(STATE_NAMES, data.x_unit, strict=True))
    Q = dict(zip(STATE_NAMES, data.Q, strict=True))
    P = dict(zip(STATE_NAMES, data.P, strict=True))
    R = dict(zip(INPUT_NAMES, data.R, strict=True))

    def dx2(i, s):
        return ((m.x[i, s] - m.x_ref[i, s]) / unit[s]) ** 2

    m.cost = pyo.Objective(
        expr=sum(Q[s] * dx2(i, s) for i in m.K for s in STATE_NAMES if Q[s])
        + sum(R[c] * (m.u[k, c] - m.u_ref[k, c]) ** 2 for k in m.K for c in INPUT_NAMES if R[c])
        + sum(P[s] * dx2(N, s) for s in STATE_NAMES if P[s])
        + (data.soft_penalty * (sum(m.s_node.values()) + sum(m.s_ray.values())) if soft else 0),
        sense=pyo.minimize,
    )
    return m


def set_pv(m: pyo.ConcreteModel, pv) -> None:
    """Write a PV's centre, velocity and shape into the model's mutable parameters.

    The PV must have the same atom structure as the one the model was built with.
    """
    _, G = atom_coordinates(pv)
    for n, d in enumerate(_AXES):
        m.pv_center[pv.name, d] = float(pv.center[n])
        m.pv_velocity[pv.name, d] = float(pv.velocity[n])
        for a in range(G.shape[1]):
            m.pv_G[pv.name, a, d] = float(G[n, a])
        for k, atom in enumerate(pv.atoms):
            for r in range(atom.H.shape[0]):
                m.pv_H[pv.name, k, r, d] = float(atom.H[r, n])
    m.pv_lipschitz[pv.name] = float(pv.lipschitz)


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
