"""Polar-set coordinates of canonical PVs, as plain numbers for the transcription.

For PV j the dual vector is ``y = G w`` with one block of coordinates ``w`` per atom
(ARCHITECTURE.md section 2): a 2-norm atom has free coordinates ``w`` (r of them) with
``w.w <= t^2``; an inf-norm atom (dual 1-norm) has ``w+ , w- >= 0`` (2r) with
``1^T (w+ + w-) <= t``; a 1-norm atom (dual inf-norm) has free ``w`` with ``-t <= w <= t``;
a halfspace block has ``z >= 0`` (r) with ``1^T z <= t``; a general p-norm atom has
``w+, w- >= 0`` with ``sum (w+)^q + (w-)^q <= t^q``. With one atom, ``t`` is the number 1;
with several, ``t_k >= 0`` are variables with ``sum_k t_k <= 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidopt.shapes import CanonicalPV, dual_order, norm_order


@dataclass(frozen=True)
class AtomCoords:
    """Coordinates of one atom's polar block.

    Attributes:
        atom: Atom index within its PV.
        kind: ``l2``, ``l1`` (dual of inf), ``linf`` (dual of 1), ``simplex`` (halfspace) or ``lq``.
        start: First coordinate index within the PV.
        size: Number of coordinates.
        nonneg: Whether the coordinates are >= 0.
        q: Dual norm order (for ``lq``).
    """

    atom: int
    kind: str
    start: int
    size: int
    nonneg: bool
    q: float = 2.0


def atom_coordinates(pv: CanonicalPV) -> tuple[list[AtomCoords], np.ndarray]:
    """Coordinate blocks of a PV's polar set and the matrix ``G`` (3 x n) with ``y = G w``."""
    blocks: list[AtomCoords] = []
    columns: list[np.ndarray] = []
    start = 0
    for k, atom in enumerate(pv.atoms):
        Ht = atom.H.T  # 3 x r
        r = Ht.shape[1]
        if atom.is_halfspace:
            blocks.append(AtomCoords(k, "simplex", start, r, True))
            columns.append(Ht)
        elif atom.norm == "2":
            blocks.append(AtomCoords(k, "l2", start, r, False))
            columns.append(Ht)
        elif atom.norm == "1":
            blocks.append(AtomCoords(k, "linf", start, r, False))
            columns.append(Ht)
        elif atom.norm == "inf":
            blocks.append(AtomCoords(k, "l1", start, 2 * r, True))
            columns.append(np.hstack([Ht, -Ht]))
        else:
            q = dual_order(norm_order(atom.norm))
            blocks.append(AtomCoords(k, "lq", start, 2 * r, True, q))
            columns.append(np.hstack([Ht, -Ht]))
        start += blocks[-1].size
    return blocks, np.hstack(columns)
