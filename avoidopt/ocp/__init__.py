"""The optimal control problem P' as a Pyomo model: transcription, bounds, duals, cost."""

from avoidopt.ocp.data import OCPData, resolve
from avoidopt.ocp.initial import apply_reference, apply_shift, apply_trajectory, apply_zero
from avoidopt.ocp.model import build_model, set_initial_condition, set_pv

__all__ = [
    "OCPData",
    "apply_reference",
    "apply_shift",
    "apply_trajectory",
    "apply_zero",
    "build_model",
    "resolve",
    "set_initial_condition",
    "set_pv",
]
