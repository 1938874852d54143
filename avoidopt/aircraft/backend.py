"""A small math backend, so the equations of motion are written once.

NumPy serves simulation and tests, Pyomo the optimisation model, CasADi symbolic checks.
Arithmetic and ``**`` are the operators of the values themselves; only the elementary
functions differ.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class MathBackend:
    """Elementary functions of one algebra."""

    name: str
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]


def numpy_backend() -> MathBackend:
    """Backend over NumPy scalars and arrays."""
    import numpy as np

    return MathBackend("numpy", np.sin, np.cos, np.sqrt)


def pyomo_backend() -> MathBackend:
    """Backend building Pyomo expressions."""
    import pyomo.environ as pyo

    return MathBackend("pyomo", pyo.sin, pyo.cos, pyo.sqrt)


def casadi_backend() -> MathBackend:
    """Backend building CasADi expressions."""
    import casadi as ca

    return MathBackend("casadi", ca.sin, ca.cos, ca.sqrt)
