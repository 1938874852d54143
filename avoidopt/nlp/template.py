"""The NLP's functions from templates: one small SX function per repeated block, mapped.

A multiple-shooting NLP repeats itself: the continuity rows of every interval compute the
same expression of different variables, and so do the exclusion rows of every node. Here
the rows of the tape are grouped into *blocks* (rows that share an operation belong to the
same block, so the six continuity rows of one interval, which share its Runge-Kutta stages, are
one block), and blocks that compute the same expression of different leaves share one
*template*. Each template is written once as SX, with its Jacobian and its Lagrangian
Hessian in its own variables; the NLP's functions are CasADi MX graphs that gather every
instance's leaves, evaluate the template with ``map`` and scatter the results into the
sparse Jacobian and Hessian (a permutation for the Jacobian, a sparse sum for the Hessian,
where blocks overlap).

Compared with one flat SX graph, differentiation costs a few templates instead of the
whole NLP, and the generated C code is some hundred kB instead of several MB, so gcc
builds it with optimisation in seconds. Values agree with the flat graph to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from avoidopt.nlp.tape import LIN, Tape, assemble, leaf_slots


@dataclass
class Template:
    """One block shape and its instances.

    Attributes:
        ops: Canonical operations ``(kind, function, local args, coefficients)``; a local
            arg ``a >= 0`` is operation ``a`` of the block, ``a < 0`` is input ``-1 - a``.
        outputs: Local reference of each of the block's rows, in row order.
        leaf_kinds: For each input, 0 variable, 1 parameter, 2 constant.
        rows: Global row of each output, one list per instance.
        leaves: Global leaf reference of each input, one list per instance.
    """

    ops: tuple
    outputs: tuple
    leaf_kinds: tuple
    rows: list[list[int]] = field(default_factory=list)
    leaves: list[list[int]] = field(default_factory=list)


def _blocks(tape: Tape, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Block id of every output row and of every operation (-1: used by no row)."""
    offsets, args, outputs = tape.offsets, tape.args, tape.outputs
    n_ops = tape.n_ops
    parent = list(range(n_rows))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    owner = [-1] * n_ops
    for row in range(n_rows):
        r = int(outputs[row])
        if r >= 0:
            if owner[r] < 0:
                owner[r] = row
            else:
                parent[find(row)] = find(owner[r])
    arg_list = args.tolist()
    off = offsets.tolist()
    # consumers come after their operands on the tape: one backward pass spreads ownership
    for op in range(n_ops - 1, -1, -1):
        o = owner[op]
        if o < 0:
            continue
        for q in arg_list[off[op]:off[op + 1]]:
            if q >= 0:
                oq = owner[q]
                if oq < 0:
                    owner[q] = o
                elif oq != o:
                    a, b = find(oq), find(o)
                    if a != b:
                        parent[a] = b
    row_block = np.array([find(r) for r in range(n_rows)], dtype=np.int64)
    op_block = np.array([row_block[o] if o >= 0 else -1 for o in owner], dtype=np.int64)
    return row_block, op_block


def templates(tape: Tape, n_rows: int) -> list[Template]:
    """Group the first ``n_rows`` outputs of the tape into blocks and blocks into templates."""
    kind, offsets, args = tape.kind.tolist(), tape.offsets.tolist(), tape.args.tolist()
    coef, function, outputs = tape.coef.tolist(), tape.function.tolist(), tape.outputs
    row_block, op_block = _blocks(tape, n_rows)
    rows_of: dict[int, list[int]] = {}
    for row, b in enumerate(row_block.tolist()):
        rows_of.setdefault(b, []).append(row)
    ops_of: dict[int, list[int]] = {b: [] for b in rows_of}
    for op, b in enumerate(op_block.tolist()):
        if b >= 0:
            ops_of[b].append(op)  # ascending: a topological order
    found: dict[tuple, Template] = {}
    for b, rows in rows_of.items():
        local: dict[int, int] = {}
        inputs: dict[int, int] = {}
        leaves: list[int] = []

        def ref(q: int, local=local, inputs=inputs, leaves=leaves) -> int:
            if q >= 0:
                return local[q]
            k = inputs.get(q)
            if k is None:
                k = inputs[q] = len(leaves)
                leaves.append(q)
            return -1 - k

        ops = []
        for op in ops_of[b]:
            lo, hi = offsets[op], offsets[op + 1]
            local_args = tuple(ref(q) for q in args[lo:hi])
            ops.append((kind[op], function[op], local_args,
                        tuple(coef[lo:hi]) if kind[op] == LIN else ()))
            local[op] = len(local)
        outs = tuple(ref(int(outputs[r])) for r in rows)
        leaf_kinds = tuple((-q - 1) % 3 for q in leaves)
        key = (tuple(ops), outs, leaf_kinds)
        t = found.get(key)
        if t is None:
            t = found[key] = Template(tuple(ops), outs, leaf_kinds)
        t.rows.append(rows)
        t.leaves.append(leaves)
    return list(found.values())


def _template_sx(t: Template) -> tuple[ca.SX, ca.SX]:
    """Inputs ``z`` and outputs of a template as SX (through :func:`assemble`)."""
    level: list[int] = []
    kinds, functions, offsets, args, coefs = [], [], [0], [], []
    for kind, function, local_args, coef in t.ops:
        level.append(1 + max((level[a] for a in local_args if a >= 0), default=0))
        kinds.append(kind)
        functions.append(function)
        # inputs become the tape's variables: input k is leaf -(3k + 1)
        args += [a if a >= 0 else 3 * a + 2 for a in local_args]
        coefs += list(coef) if kind == LIN else [0.0] * len(local_args)
        offsets.append(len(args))
    mini = Tape(
        n_vars=len(t.leaf_kinds), n_params=0, consts=np.zeros(0),
        kind=np.array(kinds, dtype=np.int8), level=np.array(level, dtype=np.int32),
        offsets=np.array(offsets, dtype=np.int64), args=np.array(args, dtype=np.int64),
        coef=np.array(coefs, dtype=float), function=np.array(functions, dtype=np.int8),
        outputs=np.array([a if a >= 0 else 3 * a + 2 for a in t.outputs], dtype=np.int64),
    )
    z, _, out = assemble(mini)
    return z, out


def build_functions(tape: Tape, n_x: int, n_p: int, m: int,
                    sense: float) -> dict[str, Any]:
    """``fn_f``, ``fn_grad``, ``fn_g``, ``fn_jac``, ``fn_hess`` and their sparsity.

    The tape's outputs are ``f`` then the ``m`` constraint bodies; the objective is row
    ``m`` of an extended constraint vector, so that its gradient comes out of the
    Jacobian and its Hessian out of the Lagrangian's with multiplier ``sense * sigma``.
    """
    consts = tape.consts
    outputs = tape.outputs
    ext = tape.with_outputs(np.concatenate([outputs[1:1 + m], outputs[:1]]))
    n_rows = m + 1
    x, p = ca.MX.sym("x", n_x), ca.MX.sym("p", n_p)
    lam, sigma = ca.MX.sym("lam", m), ca.MX.sym("sigma")
    lam_ext = ca.vertcat(lam, sense * sigma)
    leaves = ca.vertcat(x, p, ca.DM(consts))

    g_parts, g_rows = [], []
    j_parts, j_rows, j_cols = [], [], []
    h_parts, h_rows, h_cols = [], [], []
    for t in templates(ext, n_rows):
        n_inst = len(t.rows)
        z, out = _template_sx(t)
        var_in = [i for i, k in enumerate(t.leaf_kinds) if k == 0]
        zv = ca.vertcat(*[z[i] for i in var_in]) if var_in else ca.SX(0, 1)
        mult = ca.SX.sym("l", out.shape[0])
        jac = ca.jacobian(out, zv)
        hess = ca.tril(ca.hessian(ca.dot(mult, out), zv)[0]) if var_in else ca.SX(0, 0)
        leaf_pos = leaf_slots(np.array(t.leaves, dtype=np.int64).reshape(
            n_inst, len(t.leaf_kinds)), n_x, n_p)
        rows = np.array(t.rows, dtype=np.int64).reshape(n_inst, -1)  # inst x out
        Z = ca.reshape(leaves[leaf_pos.ravel().tolist()], len(t.leaf_kinds), n_inst)
        L = ca.reshape(lam_ext[rows.ravel().tolist()], rows.shape[1], n_inst)

        def mapped(fn: ca.Function, n_inst: int = n_inst) -> ca.Function:
            return fn.map(n_inst) if n_inst > 1 else fn

        g_parts.append(ca.vec(mapped(ca.Function("tg", [z], [out]))(Z)))
        g_rows.append(rows.ravel())
        var_pos = leaf_pos[:, var_in]  # inst x vars: global variable of each local one
        if jac.nnz():
            jr, jc = (np.asarray(v) for v in jac.sparsity().get_triplet())
            j_parts.append(ca.vec(mapped(ca.Function("tj", [z], [jac.nz[:]]))(Z)))
            j_rows.append(rows[:, jr].ravel())
            j_cols.append(var_pos[:, jc].ravel())
        if hess.nnz():
            hr, hc = (np.asarray(v) for v in hess.sparsity().get_triplet())
            h_parts.append(ca.vec(mapped(ca.Function("th", [z, mult], [hess.nz[:]]))(Z, L)))
            a, b = var_pos[:, hr].ravel(), var_pos[:, hc].ravel()
            h_rows.append(np.maximum(a, b))
            h_cols.append(np.minimum(a, b))
    g_ext = ca.vertcat(*g_parts)[np.argsort(np.concatenate(g_rows)).tolist()]
    f = sense * g_ext[m]
    g = g_ext[:m] if m else ca.MX(0, 1)

    jr, jc = np.concatenate(j_rows or [[]]), np.concatenate(j_cols or [[]])
    jr, jc = jr.astype(np.int64), jc.astype(np.int64)
    jv = ca.vertcat(*j_parts) if j_parts else ca.MX(0, 1)
    in_g = jr < m
    # constraint Jacobian in column-major order; every (row, variable) comes from one block
    order = np.flatnonzero(in_g)[np.lexsort((jr[in_g], jc[in_g]))]
    jac_nz = jv[order.tolist()] if len(order) else ca.MX(0, 1)
    grad_idx = np.flatnonzero(~in_g)
    grad = ca.MX(n_x, 1)
    if len(grad_idx):
        spread = ca.DM.triplet(jc[grad_idx].tolist(), list(range(len(grad_idx))),
                               [1.0] * len(grad_idx), n_x, len(grad_idx))
        grad = sense * ca.mtimes(spread, jv[grad_idx.tolist()])
    grad = ca.densify(grad)

    hr, hc = np.concatenate(h_rows or [[]]).astype(np.int64), np.concatenate(
        h_cols or [[]]).astype(np.int64)
    keys, slot = np.unique(hc * n_x + hr, return_inverse=True)  # column-major order
    if len(hr):
        total = ca.DM.triplet(slot.tolist(), list(range(len(hr))), [1.0] * len(hr),
                              len(keys), len(hr))
        hess_nz = ca.mtimes(total, ca.vertcat(*h_parts))
    else:
        hess_nz = ca.MX(0, 1)
    return {
        "fn_f": ca.Function("f", [x, p], [f]),
        "fn_grad": ca.Function("grad_f", [x, p], [grad]),
        "fn_g": ca.Function("g", [x, p], [g]),
        "fn_jac": ca.Function("jac_g", [x, p], [jac_nz]),
        "fn_hess": ca.Function("hess_l", [x, p, sigma, lam], [hess_nz]),
        "jac_rows": jr[order].astype(np.int32),
        "jac_cols": jc[order].astype(np.int32),
        "hess_rows": (keys % n_x).astype(np.int32),
        "hess_cols": (keys // n_x).astype(np.int32),
    }
