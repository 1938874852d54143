"""The user's own changes to a compiled problem's Pyomo model: honoured or refused.

``problem.model`` is a Pyomo ``ConcreteModel``, and a Pyomo user extends it: a terminal
altitude floor, a corridor, another cost term. Before each solve the model is compared
with what its NLP was compiled from (:mod:`avoidopt.nlp.signature`); a structural change
(constraints, objectives, expressions, variables, fixed flags) is compiled into the next
solve. Two changes cannot be carried out, and are refused with a one-line
:class:`~avoidopt.errors.ModelChangedError` that says what changed and what to do instead:

* bounds on ``x``, ``u`` or ``u_f``: avoidopt sets them from the flight envelope at every
  solve (add a constraint instead);
* a rebuild of an extended model (a culled PV comes within reach): the rebuilt model would
  not have the extension (switch culling off, or extend the rebuilt ``problem.model``);
* a PV parameter (``pv_center``, ``pv_velocity``, ``pv_G``, ``pv_H``, ``pv_lipschitz``,
  ``pv_norm_floor``) written on the model, by hand or with ``ocp.set_pv``: Ipopt would
  solve against that PV while the solution, its safety verdict and its record describe
  the scene's (use :meth:`~avoidopt.problem.AvoidanceProblem.move_pv` or ``set_pv``).

An extended problem has no soft fallback (the soft problem is a model of its own): when no
safe plan is found, the hard solve's outcome is the answer.
"""

from __future__ import annotations

import itertools

import numpy as np
import pyomo.environ as pyo

from avoidopt.aircraft.dynamics import INPUT_NAMES, STATE_NAMES
from avoidopt.errors import ModelChangedError
from avoidopt.nlp import CompiledNLP, compile_model
from avoidopt.nlp.signature import changes, signature
from avoidopt.ocp.envelope import Envelope

_EXTENDED = itertools.count(1)


class ModelWatch:
    """What a problem's model was compiled from, and the extensions compiled since."""

    def __init__(self, model: pyo.ConcreteModel) -> None:
        self.signature = signature(model)
        self.extensions: tuple[str, ...] = ()

    def sync(self, model: pyo.ConcreteModel, nlp: CompiledNLP, env: Envelope,
             pvs: tuple = ()) -> CompiledNLP:
        """The NLP to solve ``model`` with: ``nlp``, or a new one if the model was changed.

        ``pvs`` are the PVs the model holds (their parameters must be theirs).
        """
        _check_bounds(model, env)
        _check_pvs(model, pvs)
        now = signature(model)
        found = changes(self.signature, now)
        if not found:
            return nlp
        # compiled as the user left it; no cache entry (the key would not know the change)
        fresh = compile_model(model)
        fresh.key = f"extended-{next(_EXTENDED)}"
        self.signature = now
        self.extensions += tuple(found)
        return fresh

    def refuse_rebuild(self, reason: str) -> None:
        """Raise if a rebuild would drop the user's extensions."""
        if self.extensions:
            raise ModelChangedError(
                f"problem.model was extended ({'; '.join(self.extensions)}), but {reason} "
                "needs a rebuilt model, which would not have the extension: set "
                "culling.enabled: false in the scenario, or extend problem.model again "
                "after this rebuild")


def _check_pvs(model: pyo.ConcreteModel, pvs: tuple) -> None:
    """Refuse PV parameters changed on the model: the verdict would describe other PVs."""
    from avoidopt.ocp.model import changed_pv_parameters

    bad = changed_pv_parameters(model, pvs)
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise ModelChangedError(
            f"problem.model: {bad[0]}{more} was changed; the solution and its safety "
            "verdict would describe the scene's PV, not the one Ipopt saw: move or replace "
            "a PV with problem.move_pv(name, center_m=...) or problem.set_pv(pv)")


def _check_bounds(model: pyo.ConcreteModel, env: Envelope) -> None:
    """Refuse changed bounds on the variables whose bounds the envelope sets every solve."""
    xs = [model.x[i, s] for i in model.I for s in STATE_NAMES]
    us = [model.u[k, c] for k in model.K for c in INPUT_NAMES] + \
        [model.u_f[c] for c in INPUT_NAMES]
    for items, lb, ub in ((xs, env.x_lb, env.x_ub), (us, env.u_lb, env.u_ub)):
        lo = np.array([np.nan if v.lb is None else v.lb for v in items], dtype=float)
        up = np.array([np.nan if v.ub is None else v.ub for v in items], dtype=float)
        want_lo = np.where(np.isfinite(lb.ravel()), lb.ravel(), np.nan)
        want_up = np.where(np.isfinite(ub.ravel()), ub.ravel(), np.nan)
        bad = ~(np.isclose(lo, want_lo, rtol=0, atol=1e-12, equal_nan=True)
                & np.isclose(up, want_up, rtol=0, atol=1e-12, equal_nan=True))
        if bad.any():
            name = items[int(np.flatnonzero(bad)[0])].name
            raise ModelChangedError(
                f"problem.model: the bounds of {name} were changed; avoidopt sets the bounds "
                "of x, u and u_f from the flight envelope at every solve: add a constraint "
                "instead (for example problem.model.floor = pyo.Constraint(expr="
                "problem.model.x[50, 'zc'] >= 300))")
