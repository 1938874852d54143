"""avoidopt: aircraft avoidance trajectories by online optimisation.

Direct multiple shooting over a 3-DOF point-mass model, prohibited volumes handled through
dual variables in their polar sets, a terminal ray condition for infinite-horizon safety,
Ipopt through cyipopt.

The heavy parts (Pyomo's modelling layer, CasADi, cyipopt) are imported on first use, so
that the command line answers bad input at once. Importing avoidopt registers its compiler
as a Pyomo solver, ``pyo.SolverFactory("avoidopt")`` (:mod:`avoidopt.pyomo_solver`; this
loads ``pyomo.opt`` only, about 50 ms).
"""

from __future__ import annotations

from typing import Any

from avoidopt._version import __version__

_LAZY = {
    "AvoidanceProblem": "avoidopt.problem",
    "Solution": "avoidopt.solution",
    "Shift": "avoidopt.guess",
    "compile": "avoidopt.problem",
    "Scenario": "avoidopt.scenario",
    "load_scenario": "avoidopt.scenario",
    "simulate": "avoidopt.control",
}

__all__ = ["AvoidanceProblem", "Scenario", "Shift", "Solution", "__version__", "compile",
           "load_scenario", "simulate"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'avoidopt' has no attribute {name!r}")


def _register_pyomo_solver() -> None:
    """Make ``pyo.SolverFactory("avoidopt")`` available."""
    from avoidopt.pyomo_solver import register

    register()


_register_pyomo_solver()


def _defer_scipy_stats() -> None:
    """Leave ``scipy.stats`` to its first use (:mod:`avoidopt._deps`)."""
    from avoidopt._deps import defer_pyomo_scipy_hook

    defer_pyomo_scipy_hook()


_defer_scipy_stats()
