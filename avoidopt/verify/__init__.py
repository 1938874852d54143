"""Independent verification of result records (shares no code with the optimiser).

The names below load on first use: :mod:`~avoidopt.verify.certificate` imports cvxpy
(about 1 s in a fresh process), which :mod:`~avoidopt.verify.service` imports in a second
process while the first solves.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_NAMES = {
    "certify": "avoidopt.verify.certificate",
    "check_episode": "avoidopt.verify.certificate",
    "check_record": "avoidopt.verify.certificate",
    "flown_clearance_m": "avoidopt.verify.certificate",
    "between_nodes": "avoidopt.verify.continuous",
    "GAUGE_TOL": "avoidopt.verify.gauge",
    "pv_gauge": "avoidopt.verify.gauge",
    "ray_min_gauge": "avoidopt.verify.gauge",
}

__all__ = ["GAUGE_TOL", "between_nodes", "certify", "check_episode", "check_record",
           "flown_clearance_m", "pv_gauge", "ray_min_gauge"]


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        return getattr(import_module(_NAMES[name]), name)
    raise AttributeError(f"module 'avoidopt.verify' has no attribute {name!r}")
