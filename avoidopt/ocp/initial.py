"""Initial guesses for the decision variables."""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES


def _zero_duals(m: pyo.ConcreteModel) -> None:
    for var in (m.y_w, m.eta_w, m.y_t, m.eta_t):
        for v in var.values():
            v.set_value(0.0, skip_validation=True)


def apply_reference(m: pyo.ConcreteModel) -> None:
    """Reference initialisation: x, u from the reference, u_f = u_{N-1}, duals at zero."""
    N = m.I.last()
    for i in m.I:
        for s in STATE_NAMES:
            m.x[i, s].set_value(pyo.value(m.x_ref[i, s]), skip_validation=True)
    for k in m.K:
        for c in INPUT_NAMES:
            m.u[k, c].set_value(pyo.value(m.u_ref[k, c]), skip_validation=True)
    for c in INPUT_NAMES:
        m.u_f[c].set_value(pyo.value(m.u_ref[N - 1, c]), skip_validation=True)
    _zero_duals(m)


def apply_zero(m: pyo.ConcreteModel) -> None:
    """Zero initialisation: every decision variable at zero (Ipopt pushes it inside the bounds)."""
    for var in m.component_data_objects(pyo.Var, active=True):
        var.set_value(0.0, skip_validation=True)


def apply_trajectory(m: pyo.ConcreteModel, x: np.ndarray, u: np.ndarray,
                     u_f: np.ndarray | None = None) -> None:
    """Initialise from a given trajectory ``x`` (N+1, 6) and ``u`` (N, 3); duals at zero."""
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    for i in m.I:
        for n, s in enumerate(STATE_NAMES):
            m.x[i, s].set_value(float(x[i, n]), skip_validation=True)
    for k in m.K:
        for n, c in enumerate(INPUT_NAMES):
            m.u[k, c].set_value(float(u[k, n]), skip_validation=True)
    uf = u[-1] if u_f is None else np.asarray(u_f, float)
    for n, c in enumerate(INPUT_NAMES):
        m.u_f[c].set_value(float(uf[n]), skip_validation=True)
    _zero_duals(m)
