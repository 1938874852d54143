"""Initial guesses for the decision variables."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.aircraft.simulate import simulate_held, trim
from avoidopt.ocp.data import OCPData
from avoidopt.shapes import polar_blocks


def _guess(v: Any, value: float) -> None:
    """Set a variable's starting value; a variable the user fixed keeps its value."""
    if not v.fixed:
        v.set_value(value, skip_validation=True)


def _zero_duals(m: pyo.ConcreteModel) -> None:
    for var in (m.y_w, m.eta_w, m.y_t, m.eta_t):
        for v in var.values():
            _guess(v, 0.0)


def apply_reference(m: pyo.ConcreteModel) -> None:
    """Reference initialisation: x, u from the reference, u_f = u_{N-1}, duals at zero."""
    N = m.I.last()
    for i in m.I:
        for s in STATE_NAMES:
            _guess(m.x[i, s], m.x_ref[i, s].value)
    for k in m.K:
        for c in INPUT_NAMES:
            _guess(m.u[k, c], m.u_ref[k, c].value)
    for c in INPUT_NAMES:
        _guess(m.u_f[c], m.u_ref[N - 1, c].value)
    _zero_duals(m)


def apply_zero(m: pyo.ConcreteModel) -> None:
    """Zero initialisation: every decision variable at zero (Ipopt pushes it inside the bounds)."""
    for var in m.component_data_objects(pyo.Var, active=True):
        _guess(var, 0.0)


def apply_trajectory(m: pyo.ConcreteModel, x: np.ndarray, u: np.ndarray,
                     u_f: np.ndarray | None = None) -> None:
    """Initialise from a given trajectory ``x`` (N+1, 6) and ``u`` (N, 3); duals at zero."""
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    for i in m.I:
        for n, s in enumerate(STATE_NAMES):
            _guess(m.x[i, s], float(x[i, n]))
    for k in m.K:
        for n, c in enumerate(INPUT_NAMES):
            _guess(m.u[k, c], float(u[k, n]))
    uf = u[-1] if u_f is None else np.asarray(u_f, float)
    for n, c in enumerate(INPUT_NAMES):
        _guess(m.u_f[c], float(uf[n]))
    _zero_duals(m)


def _retrim(m: pyo.ConcreteModel, data: OCPData, x_N: np.ndarray, u_f: np.ndarray
            ) -> np.ndarray:
    """u_f trimmed again at the new end node (bank kept), so that flight is steady there.

    Steady flight (Eq. 21) holds at the old x_N only; along a climbing ray the air thins
    and the held u_f drifts off steady (V_dot 1e-5 m/s^2 per interval on
    hemisphere-cylinder). Keeps ``u_f`` when no trim exists within its bounds.
    """
    try:
        alpha, throttle = trim(data.aircraft, x_N, float(u_f[1]))
    except ValueError:
        return u_f
    new = np.array([alpha, u_f[1], throttle])
    lb = np.array([m.u_f[c].lb for c in INPUT_NAMES], float)
    ub = np.array([m.u_f[c].ub for c in INPUT_NAMES], float)
    return new if np.all((new >= lb) & (new <= ub)) else u_f


def apply_shift(m: pyo.ConcreteModel, data: OCPData, value: Callable[[Any], float],
                steps: int) -> None:
    """Shift initialisation (paper Section III.B) from a previous solution of this model.

    Drop the first ``steps`` nodes of the previous solution and move everything forward:
    states, inputs and node duals. The freed end is filled by forward simulation holding
    the terminal input u_f, which under the terminal conditions is steady straight flight
    along the terminal ray, so the previous terminal-ray dual eta certifies the old end
    node and the new ones (with the same clearance as every node and chord) and
    initialises their duals. The new u_f is trimmed at the new end node, where the held
    one is steady only up to the change of air density along the climb.

    Args:
        m: The model (its parameters already hold the new x(t0), u(t0)).
        data: The problem's numbers (aircraft, dt, integrator).
        value: Value of a variable of the previous solution.
        steps: Nodes to shift by (the elapsed time over dt).
    """
    N = m.I.last()
    k = int(steps)
    if not 0 < k <= N:
        raise ValueError(f"shift must be between 1 and N={N} nodes, got {k}")
    u_f = np.array([value(m.u_f[c]) for c in INPUT_NAMES])
    x_prev = np.array([[value(m.x[i, s]) for s in STATE_NAMES] for i in m.I])
    u_prev = np.array([[value(m.u[i, c]) for c in INPUT_NAMES] for i in m.K])
    x_new, u_new, u_f = _shifted_path(m, data, x_prev, u_prev, u_f, k)
    y_w = {idx: value(v) for idx, v in m.y_w.items()}
    y_t = {idx: value(v) for idx, v in m.y_t.items()}
    eta_w = {idx: value(v) for idx, v in m.eta_w.items()}
    eta_t = {idx: value(v) for idx, v in m.eta_t.items()}
    apply_trajectory(m, x_new, u_new, u_f)  # sets duals to zero, refilled below
    # from the old end node on, eta: it separates the whole ray (old node N and the new
    # nodes along it) with the same clearance, and so every chord between them; the old
    # y_N need not separate the first new node
    for (i, j, a), v in m.y_w.items():
        _guess(v, y_w[i + k, j, a] if i + k < N else eta_w[j, a])
    for (i, j, kk), v in m.y_t.items():
        _guess(v, y_t[i + k, j, kk] if i + k < N else eta_t[j, kk])
    for idx, v in m.eta_w.items():
        _guess(v, eta_w[idx])
    for idx, v in m.eta_t.items():
        _guess(v, eta_t[idx])


def _shifted_path(m: pyo.ConcreteModel, data: OCPData, x_prev: np.ndarray, u_prev: np.ndarray,
                  u_f: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States, inputs and u_f of a plan moved forward by ``k`` nodes (:func:`apply_shift`)."""
    tail = simulate_held(data.aircraft, x_prev[-1], np.tile(u_f, (k, 1)), data.dt_s,
                         data.integrator)[1:]
    x_new = np.vstack([x_prev[k:], tail])
    u_new = np.vstack([u_prev[k:], np.tile(u_f, (k, 1))])
    return x_new, u_new, _retrim(m, data, x_new[-1], u_f)


ABSENT, ZERO = -1, -2
"""Positions of :func:`shift_plan`: a variable that is not the NLP's (fixed), a source read as 0."""


def shift_plan(m: pyo.ConcreteModel, variables: list, steps: int) -> dict[str, np.ndarray]:
    """Where :func:`apply_shift` reads and writes, as positions in a compiled NLP's ``variables``.

    ``x`` (N+1, 6), ``u`` (N, 3) and ``u_f`` (3): the states' and inputs' positions
    (:data:`ABSENT` for a variable the user fixed); ``dual``: the node and terminal duals'
    positions and ``source``, each one's source (the dual at node ``i + steps``, the
    terminal ray's eta from the end on, :data:`ZERO` for a fixed one). Found once per NLP
    and shift (:func:`avoidopt.warmstart.shift_primal`).
    """
    pos = {id(v): n for n, v in enumerate(variables)}
    N, k = m.I.last(), int(steps)

    def at(v: Any, missing: int = ABSENT) -> int:
        return pos.get(id(v), missing)

    dual, source = [], []
    for y, eta in ((m.y_w, m.eta_w), (m.y_t, m.eta_t)):
        for (i, j, a), v in y.items():
            dual.append(at(v))
            source.append(at(y[i + k, j, a] if i + k < N else eta[j, a], ZERO))
        for v in eta.values():
            dual.append(at(v))
            source.append(at(v, ZERO))
    keep = np.array(dual, dtype=np.int64) >= 0
    return {"x": np.array([[at(m.x[i, s]) for s in STATE_NAMES] for i in m.I], dtype=np.int64),
            "u": np.array([[at(m.u[i, c]) for c in INPUT_NAMES] for i in m.K], dtype=np.int64),
            "u_f": np.array([at(m.u_f[c]) for c in INPUT_NAMES], dtype=np.int64),
            "dual": np.array(dual, dtype=np.int64)[keep],
            "source": np.array(source, dtype=np.int64)[keep]}


def apply_shift_of(m: pyo.ConcreteModel, data: OCPData, variables: list, x: np.ndarray,
                   steps: int, plan: dict[str, np.ndarray]) -> None:
    """:func:`apply_shift` from a point ``x`` of the compiled NLP whose ``variables`` these are.

    The same start, read and written by position (``plan``: :func:`shift_plan`) instead
    of one Pyomo lookup per variable: 0.15 s -> a few ms of every shifted cycle of the
    district's model (issue 45). A variable the user fixed keeps its value; a state or
    input the user fixed is read as that value (:func:`apply_shift`, given values of
    the NLP's variables only, reads it as 0).
    """
    N, k = m.I.last(), int(steps)
    if not 0 < k <= N:
        raise ValueError(f"shift must be between 1 and N={N} nodes, got {k}")
    x = np.asarray(x, dtype=float)

    def read(where: np.ndarray, var: Callable[..., Any]) -> np.ndarray:
        out = np.where(where >= 0, x[np.maximum(where, 0)], 0.0)
        for n in zip(*np.nonzero(where < 0), strict=True):  # fixed: their own value
            out[n] = float(pyo.value(var(*n)))
        return out

    states, inputs = list(m.I), list(m.K)
    x_new, u_new, u_f = _shifted_path(
        m, data, read(plan["x"], lambda i, s: m.x[states[i], STATE_NAMES[s]]),
        read(plan["u"], lambda i, c: m.u[inputs[i], INPUT_NAMES[c]]),
        read(plan["u_f"], lambda c: m.u_f[INPUT_NAMES[c]]), k)
    src = plan["source"]
    written = {"dual": np.where(src >= 0, x[np.maximum(src, 0)], 0.0),
               "x": x_new, "u": u_new, "u_f": u_f}
    for name, values in written.items():
        where = plan[name].ravel()
        for n, val in zip(where.tolist(), np.ravel(values).tolist(), strict=True):
            if n >= 0:
                variables[n].set_value(val, skip_validation=True)


def turn_trajectory(data: OCPData, x0: np.ndarray, u0: np.ndarray,
                    side: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference with the bank rolled to ``side`` * mu_max at the rate limit.

    A guess that breaks a symmetric head-on approach. Returns ``(x, u)``.
    """
    u = np.tile(u0, (data.N, 1))
    step = data.u_rate[1] * data.dt_s
    target = side * data.u_ub[1]
    mu = float(u0[1])
    for k in range(data.N):
        mu = float(np.clip(target, mu - step, mu + step))
        u[k, 1] = mu
    return simulate_held(data.aircraft, x0, u, data.dt_s, data.integrator), u


BY_NODE = frozenset({"y_w", "y_t", "y", "node_exclusion", "segment_exclusion", "node_polar",
                     "node_polar_box", "node_polar_total", "s_node"})
"""Components indexed by the sparse (node, PV, ...) pairs (:func:`avoidopt.ocp.polar.by_node`)."""


def _node_indexed(m: pyo.ConcreteModel, comp: Any) -> bool:
    """Whether the first index of a component is a node or an interval (it moves with a shift)."""
    if not comp.is_indexed():
        return False
    if comp.local_name in BY_NODE:  # sparse (node, PV) pairs: the node first
        return True
    first = next(iter(comp.index_set().subsets()))
    return any(first is s for s in (m.I, m.K, m.I_u))


def shift_sources(m: pyo.ConcreteModel, items: list, steps: int) -> np.ndarray:
    """Where each of ``items`` takes its value from when moved forward by ``steps`` nodes.

    Positions in ``items`` (variables or constraints), for :func:`shift_values`: a
    structure, found once per NLP and shift (:func:`avoidopt.warmstart.shifted_multipliers`).
    """
    where = {}
    for n, item in enumerate(items):
        where[(item.parent_component().local_name, item.index())] = n
    src = np.arange(len(items))
    moves: dict[int, bool] = {}  # per component: indexed by node or interval
    for n, item in enumerate(items):
        comp = item.parent_component()
        if (hit := moves.get(id(comp))) is None:
            hit = moves[id(comp)] = _node_indexed(m, comp)
        if not hit:
            continue
        idx = item.index()
        for step in range(steps, 0, -1):  # the entry i + steps, else the last there is
            moved = (idx[0] + step, *idx[1:]) if isinstance(idx, tuple) else idx + step
            found = where.get((comp.local_name, moved))
            if found is not None:
                src[n] = found
                break
    return src


def shift_values(m: pyo.ConcreteModel, items: list, values: np.ndarray, steps: int,
                 sources: np.ndarray | None = None) -> np.ndarray:
    """Values of the variables or constraints ``items`` moved forward by ``steps`` nodes.

    For a component indexed by node or interval, entry ``i`` takes entry ``i + steps``;
    past the end it keeps the last entry's value, as the shifted plan's tail continues
    its end (the primal tail flies u_f). Other entries keep their values. Used for
    multipliers: on 30 episodes of the trap campaign, with zeros past the end the shifted
    start of ``shift-duals`` failed in 115 of 570 cycles, holding the last in 44 (7 with
    :data:`~avoidopt.warmstart.SHIFTED_WARM_START_OPTIONS`). ``sources``: the
    :func:`shift_sources` of ``items``, where the caller has them.
    """
    src = shift_sources(m, items, steps) if sources is None else sources
    return np.asarray(values)[src]


SEPARATING_SCALE = 0.5
"""Scale of the separating polar points inside the polar set (1: on its boundary). Chosen
on 56 perturbed copies of the shipped scenarios (README, "Initial duals"): 0.5 had the
fewest iterations on average; 0.1-0.3 and 1.0 had worse tails."""


def apply_separating_duals(m: pyo.ConcreteModel, data: OCPData) -> None:
    """Node and terminal duals at the polar points that separate the current nodes best.

    For node i and PV j, ``y_ij`` is :data:`SEPARATING_SCALE` times the polar point with
    ``(p_i - c_j)^T y = gauge`` (Lemma 2): the active atom's
    :meth:`~avoidopt.shapes.atoms.Atom.polar_point`. With chords, ``y_i`` also has to
    separate node i + 1: it is taken at the chord's midpoint. ``eta_j`` takes node N's.
    """
    N = m.I.last()
    p = np.array([[m.x[i, s].value for s in ("xc", "yc", "zc")] for i in m.I], dtype=float)
    for pv in data.pvs:
        j = pv.name
        d = p - (pv.center + np.outer(data.t_s, pv.velocity))
        node_d = d
        if data.between_nodes:
            d = np.vstack([0.5 * (d[:-1] + d[1:]), d[-1:]])
        blocks, _ = polar_blocks(pv)
        for i in m.I:
            if j in m.J_dual and i >= m.first_row[j]:
                _set_polar(m.y_w, m.y_t, (i, j), *_separating(pv, blocks, d[i]))
        _set_polar(m.eta_w, m.eta_t, (j,), *_separating(pv, blocks, node_d[N]))


def _separating(pv, blocks: list, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar coordinates and atom scales of the best separating polar point of ``d``."""
    k = int(np.argmax([float(a.gauge(d)) for a in pv.atoms]))
    w = np.zeros(sum(b.size for b in blocks))
    w[blocks[k].start:blocks[k].start + blocks[k].size] = (
        SEPARATING_SCALE * pv.atoms[k].polar_point(d))
    t = np.zeros(len(pv.atoms))
    t[k] = SEPARATING_SCALE
    return w, t


def _set_polar(w_var, t_var, head: tuple, w: np.ndarray, t: np.ndarray) -> None:
    for a, value in enumerate(w.tolist()):
        _guess(w_var[(*head, a)], value)
    if len(t) > 1:
        for k, value in enumerate(t.tolist()):
            _guess(t_var[(*head, k)], value)
