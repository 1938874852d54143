"""Import costs of the chosen dependencies that avoidopt need not pay."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

_ASKED: set[str] = set()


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


def cyipopt_without_scipy() -> None:
    """Ask for cyipopt to be imported without its SciPy interface in this process.

    cyipopt's ``__init__`` imports ``cyipopt.scipy_interface``, which imports
    ``scipy.optimize`` and ``scipy.sparse`` when SciPy is installed: 0.3 s of a fresh
    ``avoidopt solve``, whose solve needs no other SciPy, for ``cyipopt.minimize_ipopt``,
    which avoidopt never calls. When this was asked for before cyipopt and SciPy are first
    imported, :func:`avoidopt.nlp.library.load_cyipopt` hides SciPy while it imports
    cyipopt (:func:`scipy_hidden`): cyipopt takes its own path for an installation without
    SciPy (``cyipopt.Problem`` is the same; ``minimize_ipopt`` says to install SciPy), and
    SciPy stays importable for everything else. Only the ``avoidopt`` console script asks
    (:mod:`avoidopt.launch`): in a notebook or a program that imports avoidopt, cyipopt is
    whole.
    """
    _ASKED.add("cyipopt_without_scipy")


def cyipopt_without_scipy_asked() -> bool:
    """Whether :func:`cyipopt_without_scipy` was called in this process."""
    return "cyipopt_without_scipy" in _ASKED


class _HideScipy:
    """A meta-path finder for which ``scipy`` and its submodules do not exist."""

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        if name == "scipy" or name.startswith("scipy."):
            raise ImportError(f"{name} is hidden for the moment", name=name)


@contextlib.contextmanager
def scipy_hidden() -> Iterator[None]:
    """Within the block, importing SciPy (not yet imported) raises ImportError."""
    finder = _HideScipy()
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)
