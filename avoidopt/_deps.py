"""Import costs of the chosen dependencies that avoidopt need not pay."""

from __future__ import annotations

import sys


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
