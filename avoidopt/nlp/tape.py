"""The recorded expression tape: a Pyomo expression DAG as flat integer arrays.

A reference ``r >= 0`` is operation ``r``; leaves are negative: variable ``k`` is
``-(3k + 1)``, parameter ``k`` is ``-(3k + 2)`` and constant ``k`` is ``-(3k + 3)``.
Every operation has a level, one more than its deepest operand (leaves are level 0), so
all operations of one level can be evaluated together. The compiler
(:mod:`avoidopt.nlp.compile`) writes tapes, the templates (:mod:`avoidopt.nlp.template`)
read them, the cache stores them (:meth:`Tape.arrays`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

KIND_CODES = ("lin", "mul", "div", "pow", "abs", "unary", "if", "max", "min", "le", "lt",
              "eq")
"""Operation kinds, by their code in :attr:`Tape.kind`."""
LIN = KIND_CODES.index("lin")

UNARY = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
    "log10": ca.log10, "sqrt": ca.sqrt, "asin": ca.asin, "acos": ca.acos, "atan": ca.atan,
    "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "asinh": ca.asinh, "acosh": ca.acosh,
    "atanh": ca.atanh, "ceil": ca.ceil, "floor": ca.floor,
}
"""Unary functions, by their code in :attr:`Tape.function` (the order of this dict)."""
BINARY = {"mul": ca.times, "div": ca.rdivide, "pow": ca.power, "max": ca.fmax,
          "min": ca.fmin, "le": ca.le, "lt": ca.lt, "eq": ca.eq}
"""Binary operations; the comparisons (in an ``Expr_if`` condition) are 1 or 0."""


@dataclass(frozen=True)
class Tape:
    """A recorded expression DAG and the references of its outputs.

    Attributes:
        n_vars: Number of variables (leaves ``-(3k + 1)``).
        n_params: Number of parameters (leaves ``-(3k + 2)``).
        consts: Constant values (leaves ``-(3k + 3)``).
        kind: Code in :data:`KIND_CODES` of each operation.
        level: Level of each operation (1 + its deepest operand's).
        offsets: Operation ``op``'s operands are ``args[offsets[op]:offsets[op + 1]]``.
        args: Operand references of all operations.
        coef: One coefficient per operand of a ``lin`` operation (0 for other kinds).
        function: Code in :data:`UNARY` of a ``unary`` operation (-1 otherwise).
        outputs: References of the outputs.
    """

    n_vars: int
    n_params: int
    consts: np.ndarray
    kind: np.ndarray
    level: np.ndarray
    offsets: np.ndarray
    args: np.ndarray
    coef: np.ndarray
    function: np.ndarray
    outputs: np.ndarray

    @property
    def n_ops(self) -> int:
        """Number of operations."""
        return len(self.kind)

    def with_outputs(self, outputs: np.ndarray) -> Tape:
        """The same operations with other outputs."""
        return replace(self, outputs=np.asarray(outputs, dtype=np.int64))

    def arrays(self) -> dict[str, np.ndarray]:
        """The tape as flat numpy arrays (what the cache stores)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["n_vars"] = np.array([self.n_vars])
        out["n_params"] = np.array([self.n_params])
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> Tape:
        """The tape of :meth:`arrays`' output (KeyError when one is missing)."""
        values = {f.name: arrays[f.name] for f in fields(cls)}
        values["n_vars"] = int(np.asarray(values["n_vars"]).ravel()[0])
        values["n_params"] = int(np.asarray(values["n_params"]).ravel()[0])
        return cls(**values)

    def leaf_slots(self, refs: np.ndarray) -> np.ndarray:
        """Position of each leaf reference (< 0) in the vector ``[x; p; consts]``."""
        return leaf_slots(refs, self.n_vars, self.n_params)

    def needed(self, outputs: np.ndarray) -> np.ndarray:
        """Indices of the operations the ``outputs`` depend on (ascending)."""
        offsets, args = self.offsets.tolist(), self.args.tolist()
        need = [False] * self.n_ops
        for r in np.asarray(outputs).tolist():
            if r >= 0:
                need[r] = True
        for op in range(self.n_ops - 1, -1, -1):
            if need[op]:
                for q in args[offsets[op]:offsets[op + 1]]:
                    if q >= 0:
                        need[q] = True
        return np.flatnonzero(need)


def leaf_slots(refs: np.ndarray, n_x: int, n_p: int) -> np.ndarray:
    """Position of each leaf reference (< 0) in the vector ``[x; p; consts]``.

    Entries for operation references (>= 0) are meaningless.
    """
    kind, k = (-refs - 1) % 3, (-refs - 1) // 3
    return np.where(kind == 0, k, np.where(kind == 1, n_x + k, n_x + n_p + k))


def assemble(tape: Tape, outputs: np.ndarray | None = None) -> tuple[ca.SX, ca.SX, ca.SX]:
    """SX of a tape's outputs, built level by level with one vector operation per kind.

    Returns ``(x, p, outputs)``; ``outputs`` defaults to the tape's, and only the
    operations they need are built. A scalar SX operation from Python costs tens of
    microseconds, so translating node by node dominated the compile; here each level
    costs a handful of calls whatever its width.
    """
    n_x, n_p = tape.n_vars, tape.n_params
    kind, offsets = tape.kind, tape.offsets
    x = ca.SX.sym("x", n_x)
    p = ca.SX.sym("p", n_p)
    base = n_x + n_p + len(tape.consts)
    # one slot per leaf and operation; each level's results are written into their slots,
    # so the vector is never rebuilt
    work = ca.vertcat(x, p, ca.DM(tape.consts), ca.SX.zeros(len(kind)))
    size = work.shape[0]

    def pos(refs: np.ndarray) -> np.ndarray:
        return np.where(refs >= 0, base + refs, leaf_slots(refs, n_x, n_p))

    slots = pos(tape.args)
    unary = list(UNARY.values())
    outputs = tape.outputs if outputs is None else np.asarray(outputs, dtype=np.int64)
    needed = tape.needed(outputs)
    sub = np.lexsort((tape.function[needed], kind[needed], tape.level[needed]))
    order = needed[sub]
    keys = np.stack([tape.level[order], kind[order], tape.function[order]], axis=1)
    starts = np.flatnonzero(np.any(np.diff(keys, axis=0) != 0, axis=1)) + 1
    for ops in np.split(order, starts):
        if not len(ops):
            continue
        name = KIND_CODES[kind[ops[0]]]
        lo, hi = offsets[ops], offsets[ops + 1]
        if name == "lin":
            sizes = hi - lo
            rows = np.repeat(np.arange(len(ops)), sizes)
            take = np.repeat(lo - (np.cumsum(sizes) - sizes), sizes) + np.arange(sizes.sum())
            matrix = ca.DM.triplet(rows.tolist(), slots[take].tolist(),
                                   tape.coef[take].tolist(), len(ops), size)
            piece = ca.mtimes(matrix, work)
        else:
            operands = [work[slots[lo + k].tolist()] for k in range(int(hi[0] - lo[0]))]
            if name == "unary":
                piece = unary[tape.function[ops[0]]](operands[0])
            elif name == "abs":
                piece = ca.fabs(operands[0])
            elif name == "if":
                piece = ca.if_else(*operands)
            else:
                piece = BINARY[name](*operands)
        work[(base + ops).tolist()] = piece
    return x, p, (work[pos(outputs).tolist()] if len(outputs) else ca.SX(0, 1))
