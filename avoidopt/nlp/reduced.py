"""The NLP cyipopt sees without the variables held fixed and the rows left free.

:func:`~avoidopt.nlp.ipopt.solve_nlp` can hold variables at 0 and leave rows without
bounds for one solve (the pairs without rows of :mod:`avoidopt.ocp.near`). Ipopt would take
fixed variables out itself, but cyipopt still asks the callbacks for every Jacobian and
Hessian value and copies them one Python-indexed element at a time (on the ridge's 20,791
variables about 50 ms a Hessian of a 60 ms iteration), and a free row still costs Ipopt a
slack and a row of its linear system. :class:`Reduced` serves Ipopt only the rest: the
compiled functions run on the whole point (the fixed entries at their value) and their
values are taken at the kept entries, with the structures renumbered. :func:`expand` puts
the answer back in the whole NLP's order: the fixed variables at their value, the free
rows' and fixed variables' multipliers at 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class Reduced:
    """A cyipopt problem object of the kept variables and rows of another.

    Args:
        full: The whole NLP's problem object (:class:`~avoidopt.nlp.ipopt._Callbacks`).
        jac: The whole Jacobian's rows and columns.
        hess: The whole Hessian's rows and columns (lower triangle).
        x_full: The whole point: the fixed entries hold their value.
        keep_x: Positions of the kept variables.
        keep_g: Positions of the kept rows.
        m: The whole NLP's row count.
    """

    def __init__(self, full: Any, jac: tuple[np.ndarray, np.ndarray],
                 hess: tuple[np.ndarray, np.ndarray], x_full: np.ndarray,
                 keep_x: np.ndarray, keep_g: np.ndarray, m: int):
        self.full = full
        self.x_full = np.array(x_full, dtype=float)
        self.keep_x, self.keep_g = keep_x, keep_g
        new_x = np.full(len(x_full), -1)
        new_x[keep_x] = np.arange(len(keep_x))
        new_g = np.full(m, -1)
        new_g[keep_g] = np.arange(len(keep_g))
        jr, jc = (np.asarray(a) for a in jac)
        self.jac_at = np.flatnonzero((new_g[jr] >= 0) & (new_x[jc] >= 0))
        self._jac_structure = (new_g[jr[self.jac_at]], new_x[jc[self.jac_at]])
        hr, hc = (np.asarray(a) for a in hess)
        self.hess_at = np.flatnonzero((new_x[hr] >= 0) & (new_x[hc] >= 0))
        self._hess_structure = (new_x[hr[self.hess_at]], new_x[hc[self.hess_at]])
        self.lam_full = np.zeros(m)

    def _whole(self, x: np.ndarray) -> np.ndarray:
        self.x_full[self.keep_x] = x
        return self.x_full

    def objective(self, x):
        """The objective at the kept variables ``x``."""
        return self.full.objective(self._whole(x))

    def gradient(self, x):
        """The objective's gradient, kept entries."""
        return self.full.gradient(self._whole(x))[self.keep_x]

    def constraints(self, x):
        """The kept rows' values."""
        return self.full.constraints(self._whole(x))[self.keep_g]

    def jacobian(self, x):
        """The Jacobian's values of kept rows and variables."""
        return self.full.jacobian(self._whole(x))[self.jac_at]

    def jacobianstructure(self):
        """The kept Jacobian entries' rows and columns, renumbered."""
        return self._jac_structure

    def hessian(self, x, lagrange, obj_factor):
        """The Lagrangian Hessian's values of kept variables (free rows' multipliers 0)."""
        self.lam_full[self.keep_g] = lagrange
        return self.full.hessian(self._whole(x), self.lam_full, obj_factor)[self.hess_at]

    def hessianstructure(self):
        """The kept Hessian entries' rows and columns, renumbered."""
        return self._hess_structure

    def intermediate(self, *args):
        """Ipopt's per-iteration call, passed on."""
        return self.full.intermediate(*args)


def expand(keep: np.ndarray, values: np.ndarray, whole: np.ndarray) -> np.ndarray:
    """``whole`` (a copy) with ``values`` at the kept positions ``keep``."""
    out = np.array(whole, dtype=float)
    out[keep] = values
    return out


def reduce_problem(full: Any, nlp: Any, x0: np.ndarray, fixed: np.ndarray | None,
                   free: np.ndarray | None, warm: dict[str, np.ndarray]
                   ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The problem object cyipopt is to see, the kept variables and rows, the warm start.

    ``full`` itself, every position and ``warm`` as given when nothing is ``fixed`` or
    ``free``; else a :class:`Reduced` of it and ``warm``'s kept entries.
    """
    keep_x, keep_g = np.arange(nlp.n), np.arange(nlp.m)
    if (fixed is None or not len(fixed)) and (free is None or not len(free)):
        return full, keep_x, keep_g, warm
    keep_x = np.setdiff1d(keep_x, [] if fixed is None else fixed)
    keep_g = np.setdiff1d(keep_g, [] if free is None else free)
    obj = Reduced(full, (nlp.jac_rows, nlp.jac_cols), (nlp.hess_rows, nlp.hess_cols), x0,
                  keep_x, keep_g, nlp.m)
    return obj, keep_x, keep_g, {k: v[keep_g] if k == "mult_g" else v[keep_x]
                                 for k, v in warm.items()}
