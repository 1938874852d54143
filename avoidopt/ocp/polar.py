"""The polar sets in the transcription: each PV's polar blocks as Pyomo variables and rows.

For PV j the dual vector is ``y = G w``, one block of coordinates ``w`` per atom, each
owned by its atom (:mod:`avoidopt.shapes.atoms`). With one atom the block's scale ``t``
is the number 1; with several, ``t_k >= 0`` are variables with ``sum_k t_k <= 1``.
:data:`POLAR_ROWS` maps each block type to its smooth Pyomo row.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyomo.environ as pyo

from avoidopt.shapes import (
    CanonicalPV,
    HalfspacePolar,
    InfNormPolar,
    OneNormPolar,
    PNormPolar,
    PolarBlock,
    TwoNormPolar,
    polar_blocks,
)


def _two_norm_row(w: Sequence[Any], t: Any, b: PolarBlock) -> Any:
    return sum(x ** 2 for x in w) <= t ** 2


def _sum_row(w: Sequence[Any], t: Any, b: PolarBlock) -> Any:
    return sum(w) <= t


def _q_norm_row(w: Sequence[Any], t: Any, b: PolarBlock) -> Any:
    # on the nonnegative split coordinates, written |w|^q: defined (and with a zero first
    # derivative at 0) also for the tiny negative values of Ipopt's bound relaxation
    return sum(abs(x) ** b.q for x in w) <= t ** b.q


ROW_ROUNDING = 1e-6
"""``eps`` of a declared row's 2-norm terms: ``|(x, eps t)|`` in place of ``|x|``, smooth
at ``x = 0``. It only shrinks the polar set: the row holds for ``(1 - eps W) y`` whenever
``y`` is in it (``W`` the rounded terms' total weight); gauges short by at most that
share, none long."""


def _declared_row(w: Sequence[Any], t: Any, b: PolarBlock) -> Any:
    """The row ``sum_i weight_i ||L_i w||_{q_i} <= t`` read from the block's declaration.

    For a block with no row of its own in :data:`POLAR_ROWS`. Each term is written convex
    and smooth: a 1-norm of a map with nonnegative entries on nonnegative coordinates is
    its sum (linear); a 2-norm is ``|(x, eps t)|`` (:data:`ROW_ROUNDING`). A squared form
    ``|x|^2 <= (t - rest)^2`` would be concave in the rest (Ipopt stalled on a capsule's).

    Raises:
        ValueError: A term these forms do not cover.
    """
    lower = b.lower()
    total = 0.0
    for term in b.terms():
        L = np.eye(b.size) if term.L is None else np.asarray(term.L, float)
        x = [sum(float(c) * w[a] for a, c in enumerate(row) if c != 0.0) for row in L]
        if term.q == 1.0 and np.all(L >= 0.0) and np.all(lower[np.any(L != 0.0, axis=0)] >= 0.0):
            total = total + term.weight * sum(x)
        elif term.q == 2.0:
            total = total + term.weight * pyo.sqrt(sum(v * v for v in x) + (ROW_ROUNDING * t) ** 2)
        else:
            raise ValueError(f"{type(b).__name__}: no smooth row for its {term.q:g}-norm term; "
                             "give the block a row in avoidopt.ocp.polar.POLAR_ROWS")
    return total <= t


POLAR_ROWS: dict[type[PolarBlock], Callable[[Sequence[Any], Any, PolarBlock], Any] | None] = {
    TwoNormPolar: _two_norm_row,
    PNormPolar: _q_norm_row,
    InfNormPolar: _sum_row,
    HalfspacePolar: _sum_row,
    OneNormPolar: None,  # no joint row: each coordinate is boxed, |w_a| <= t
}
"""Polar block type -> its row ``||w||_q <= t`` (None: a box, bounds or two rows per
coordinate). A block type not listed gets the row its declaration gives
(:func:`_declared_row`)."""


def _row_of(b: PolarBlock) -> Callable[[Sequence[Any], Any, PolarBlock], Any] | None:
    """The row builder of block ``b`` (None: boxed coordinates)."""
    return POLAR_ROWS.get(type(b), _declared_row)


@dataclass(frozen=True)
class PolarLayout:
    """One PV's polar coordinates: its blocks and ``G`` (3 x n) with ``y = G w``."""

    blocks: tuple[PolarBlock, ...]
    G: np.ndarray

    @property
    def single(self) -> bool:
        """One atom: the scale t is 1."""
        return len(self.blocks) == 1

    @property
    def size(self) -> int:
        """Number of polar coordinates."""
        return self.G.shape[1]

    def block_of(self, a: int) -> PolarBlock:
        """The block holding coordinate ``a``."""
        return next(b for b in self.blocks if a in b.coords)

    def row_blocks(self) -> list[PolarBlock]:
        """Blocks with a joint row."""
        return [b for b in self.blocks if _row_of(b) is not None]

    def box_coords(self) -> list[int]:
        """Boxed coordinates that need rows ``-t <= w_a <= t`` (several atoms)."""
        if self.single:
            return []
        return [a for b in self.blocks if _row_of(b) is None for a in b.coords]

    def bounds(self, a: int) -> tuple[float | None, float | None]:
        """Bounds of coordinate ``a``: its block's lower bound, [-1, 1] when boxed with t = 1."""
        b = self.block_of(a)
        lo = float(b.lower()[a - b.start])
        if np.isfinite(lo):
            return lo, None
        if _row_of(b) is None and self.single:
            return -1.0, 1.0
        return None, None


def layout(pv: CanonicalPV) -> PolarLayout:
    """The polar layout of a PV."""
    blocks, G = polar_blocks(pv)
    return PolarLayout(tuple(blocks), G)


def by_node(m: pyo.ConcreteModel, entries: list[tuple]) -> list[tuple]:
    """``(i, *entry)`` for every node ``i`` and entry (a PV first), from the PV's first row on.

    Node-major, as the product ``m.I x entries`` was: with every first row at 0, the same
    indices in the same order.
    """
    first = m.first_row
    return [(i, *e) for i in m.I for e in entries if i >= first[e[0]]]


def add_polar_variables(m: pyo.ConcreteModel, lay: dict[str, PolarLayout]) -> None:
    """``y_w``, ``eta_w``, atom scales ``y_t``, ``eta_t`` and the expressions ``y``, ``eta``.

    ``y`` and ``eta`` sum the entries of ``m.pv_G`` only: those of each PV's ``G`` that
    are nonzero (``m.GW``).
    """
    terms: dict[tuple[str, str], list[int]] = {(j, d): [] for j in m.J for d in m.D}
    for j, a, d in m.GW:
        terms[j, d].append(a)

    def w_bounds(_, *idx):
        return lay[idx[-2]].bounds(idx[-1])

    m.y_w = pyo.Var(by_node(m, [(j, a) for (j, a) in m.W if j in m.J_dual]),
                    bounds=w_bounds, initialize=0.0)
    m.eta_w = pyo.Var(m.W, bounds=w_bounds, initialize=0.0)
    m.y_t = pyo.Var(by_node(m, [(j, k) for (j, k) in m.T if j in m.J_dual]),
                    bounds=(0.0, 1.0), initialize=0.0)
    m.eta_t = pyo.Var(m.T, bounds=(0.0, 1.0), initialize=0.0)
    m.y = pyo.Expression(by_node(m, [(j, d) for j in m.J_dual for d in m.D]),
                         rule=lambda _, i, j, d: sum(
                             m.pv_G[j, a, d] * m.y_w[i, j, a] for a in terms[j, d]))
    m.eta = pyo.Expression(m.J, m.D, rule=lambda _, j, d: sum(
        m.pv_G[j, a, d] * m.eta_w[j, a] for a in terms[j, d]))


def _polar_row(lay: PolarLayout, k: int, w: Callable[[int], Any], t: Callable[[int], Any]):
    b = lay.blocks[k]
    return _row_of(b)([w(a) for a in b.coords], 1.0 if lay.single else t(k), b)


def _rows(lay: dict[str, PolarLayout], js) -> tuple[list, list]:
    atoms = [(j, b.atom) for j in js for b in lay[j].row_blocks()]
    boxed = [(j, a) for j in js for a in lay[j].box_coords()]
    return atoms, boxed


def add_node_polar(m: pyo.ConcreteModel, lay: dict[str, PolarLayout]) -> None:
    """Every node dual ``y_i`` in its PV's polar set: rows, boxes and the atom total."""
    atoms, boxed = _rows(lay, m.J_dual)
    m.node_polar = pyo.Constraint(by_node(m, atoms), rule=lambda _, i, j, k: _polar_row(
        lay[j], k, lambda a: m.y_w[i, j, a], lambda kk: m.y_t[i, j, kk]))
    m.SIGN = pyo.Set(initialize=(-1, 1))
    m.node_polar_box = pyo.Constraint(
        by_node(m, [(j, a, s) for j, a in boxed for s in m.SIGN]),
        rule=lambda _, i, j, a, s: s * m.y_w[i, j, a] <= m.y_t[i, j, lay[j].block_of(a).atom])
    m.node_polar_total = pyo.Constraint(
        by_node(m, [(j,) for j in m.J_dual if not lay[j].single]),
        rule=lambda _, i, j: sum(m.y_t[i, j, k] for k in range(len(lay[j].blocks))) <= 1.0)


def add_terminal_polar(m: pyo.ConcreteModel, lay: dict[str, PolarLayout]) -> None:
    """Every terminal-ray dual ``eta_j`` in its PV's polar set."""
    atoms, boxed = _rows(lay, m.J)
    m.terminal_polar = pyo.Constraint(atoms, rule=lambda _, j, k: _polar_row(
        lay[j], k, lambda a: m.eta_w[j, a], lambda kk: m.eta_t[j, kk]))
    m.terminal_polar_box = pyo.Constraint(
        boxed, m.SIGN,
        rule=lambda _, j, a, s: s * m.eta_w[j, a] <= m.eta_t[j, lay[j].block_of(a).atom])
    m.terminal_polar_total = pyo.Constraint(
        [j for j in m.J if not lay[j].single],
        rule=lambda _, j: sum(m.eta_t[j, k] for k in range(len(lay[j].blocks))) <= 1.0)
