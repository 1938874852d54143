"""Import costs of the chosen dependencies that avoidopt need not pay."""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from typing import Any


def defer_pyomo_scipy_hook() -> None:
    """Keep an import of scipy from pulling in ``scipy.stats`` through Pyomo's import hook.

    Pyomo's ``attempt_import("scipy")`` puts an import hook on ``scipy`` whose callback
    imports ``scipy.stats``, ``.integrate``, ``.sparse`` and ``.spatial`` the moment anyone
    imports scipy: 0.4-0.9 s of a fresh process here (SciPy 1.17 parses some 600
    docstrings in ``scipy.stats``), for modules a solve never calls; cyipopt's
    ``scipy_interface`` and the verifier's gauges import scipy. Without the hook,
    Pyomo's deferred ``scipy`` still resolves, and runs the same callback, on its first
    use by Pyomo (``scipy.stats`` or ``scipy_available``): nothing Pyomo relies on is
    lost, it only comes later.
    The hook lives in a private registry of ``pyomo.common.dependencies``; where that
    changes, nothing is done and the import is as slow as before.
    """
    try:
        from pyomo.common import dependencies
    except ImportError:
        return
    finder = getattr(dependencies, "DeferredImportCallbackFinder", None)
    hooks = getattr(finder, "_callbacks", None)
    if isinstance(hooks, dict) and "scipy" not in sys.modules:
        hooks.pop("scipy", None)


class _DeferredStats(types.ModuleType):
    """Stands in for ``scipy.stats`` until something other than ``entropy`` is asked of it."""

    def __getattr__(self, name: str) -> Any:
        return getattr(_real_stats(), name)


def _real_stats() -> types.ModuleType:
    """Import the real ``scipy.stats`` in place of the stand-in (once) and return it."""
    held = sys.modules.get("scipy.stats")
    if held is not None and not isinstance(held, _DeferredStats):
        return held
    sys.modules.pop("scipy.stats", None)
    return importlib.import_module("scipy.stats")  # also sets scipy.stats on scipy


def _entropy(*args: Any, **kwargs: Any) -> Any:
    return _real_stats().entropy(*args, **kwargs)


def defer_scipy_stats() -> None:
    """Let cvxpy import without importing ``scipy.stats`` (0.4-0.5 s of its 1.3-1.5 s here).

    cvxpy's ``quantum_rel_entr`` atom does ``from scipy.stats import entropy`` at import,
    for its numeric value only; the verifier never evaluates it. Called before cvxpy is
    imported, this puts a stand-in for ``scipy.stats`` in place: its ``entropy`` calls the
    real function, and any other attribute imports the real module, which then replaces
    the stand-in. Whatever asks ``scipy.stats`` for something gets the real thing, only
    later. For the verifier's own process (:mod:`avoidopt.verify.service`); nothing is
    done once ``scipy.stats`` is imported.
    """
    if "scipy.stats" in sys.modules:
        return
    spec = importlib.util.find_spec("scipy.stats")  # imports scipy (lazy), not scipy.stats
    if spec is None:
        return
    stand_in = _DeferredStats("scipy.stats", "stands in for scipy.stats until first used")
    stand_in.entropy = _entropy  # type: ignore[attr-defined]
    # a package: ``from scipy.stats import entropy`` looks for __path__ before entropy
    stand_in.__path__ = list(spec.submodule_search_locations or [])
    sys.modules["scipy.stats"] = stand_in
