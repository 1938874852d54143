"""The detour guess: the cheapest offset of the reference path that clears every PV.

ACAS X chooses among a few resolutions, fast; this chooses among a few hundred paths, with
no optimiser. Each candidate is the reference's node positions moved sideways (along the
horizontal normal of its heading) by up to :data:`DY_M` and up or down by up to
:data:`DZ_M` (within the altitude bounds), growing from nothing at x(t0) by one of
:data:`SHAPES`. Its chords and its terminal ray (the straight line on from its last two
nodes) are checked against every PV near it with the closed-form distances of
:mod:`avoidopt.verify.clearance` (:func:`scene_index`). Those that keep the clearance
asked plus :data:`PAD_M` are ranked by the NLP's own cost (Eq. 11) of the states and
inputs read off the path (checked cheapest first, :data:`BATCH` at a time), and the
cheapest is the guess, with the duals that separate its nodes. Where the reference itself
clears, or no candidate does, the guess is the reference.

The states are the path's: flight-path angle and heading from its differences, the
reference's airspeed; the inputs the reference's, with the bank of the path's turn rate
(``tan mu = V chi' / g``). They need not satisfy the dynamics: Ipopt's multiple shooting
starts from any point. A detour is not a plan and is never flown.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from avoidopt.aircraft import atmosphere as isa
from avoidopt.verify.clearance import Clearance, Segments
from avoidopt.verify.regions import from_record

DY_M = np.arange(-150.0, 151.0, 15.0)
"""Sideways offsets (m, left of the reference's heading positive) at the horizon's end."""
DZ_M = np.arange(-40.0, 41.0, 8.0)
"""Vertical offsets (m) at the horizon's end, clipped to :data:`BOUND_GUARD_M` inside the
altitude bounds (node and terminal)."""
BOUND_GUARD_M = 3.0
"""How far (m) inside the altitude bounds a detour ends at most."""
SHAPES = ("ramp", "step")
"""How an offset grows over the horizon's time share ``s``: ``ramp`` as ``s^2`` (a steady
sideways acceleration: a gentle turn held), ``step`` as ``3 s^2 - 2 s^3`` (a turn and its
reversal: it ends parallel to the reference)."""
PAD_M = 1.0
"""A detour is clear when it keeps the clearance asked plus this (m)."""
BATCH = 32
"""Candidates checked at a time, cheapest first."""
REACH_M = 25.0
"""Distances are computed exactly up to the clearance plus this (m)."""


def _shape(name: str, s: np.ndarray) -> np.ndarray:
    return s * s if name == "ramp" else s * s * (3.0 - 2.0 * s)


def paths(x_ref: np.ndarray, t_s: np.ndarray, z_lo_m: float, z_hi_m: float
          ) -> tuple[list[str], np.ndarray]:
    """Every candidate's node positions: names and positions (C, N + 1, 3), m.

    ``x_ref``: the reference's states (N + 1, 6); ``t_s``: node times from x(t0) (s);
    ``z_lo_m``, ``z_hi_m``: the altitude bounds a detour's end keeps inside.
    """
    s = (t_s - t_s[0]) / (t_s[-1] - t_s[0])
    chi = x_ref[:, 4]
    left = np.column_stack([-np.sin(chi), np.cos(chi), np.zeros_like(chi)])
    up = np.array([0.0, 0.0, 1.0])
    z_end = x_ref[-1, 2]
    dz = np.unique(np.clip(DZ_M, z_lo_m + BOUND_GUARD_M - z_end, z_hi_m - BOUND_GUARD_M - z_end))
    names, out = [], []
    for shape in SHAPES:
        w = _shape(shape, s)[:, None]
        for dy in DY_M:
            for h in dz:
                names.append(f"{shape}:{dy:+.0f}:{h:+.0f}")
                out.append(x_ref[:, :3] + w * (dy * left + h * up))
    return names, np.array(out)


def flown_as(p: np.ndarray, t_s: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray,
             u_lb: np.ndarray, u_ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (N + 1, 6) and inputs (N, 3) read off a path's positions ``p`` (N + 1, 3).

    The first state is the reference's (x(t0)); the bank follows the path's turn rate.
    """
    v = np.gradient(p, t_s, axis=0, edge_order=2)
    gamma = np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))
    chi = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    chi += 2.0 * np.pi * np.round((x_ref[0, 4] - chi[0]) / (2.0 * np.pi))  # its branch
    x = np.column_stack([p, gamma, chi, x_ref[:, 5]])
    x[0] = x_ref[0]
    turn = np.gradient(x[:, 4], t_s, edge_order=2)[:-1]
    u = np.array(u_ref, float)
    u[:, 1] = np.clip(np.arctan(x_ref[:-1, 5] * turn / isa.G0_MPS2), u_lb[1], u_ub[1])
    return x, u


def cost(data: Any, x_ref: np.ndarray, u_ref: np.ndarray, x: np.ndarray,
         u: np.ndarray) -> float:
    """The NLP's cost (Eq. 11, without the soft penalty) of states ``x`` and inputs ``u``."""
    dx2 = ((x - x_ref) / data.x_unit) ** 2
    return float(np.sum(dx2[:-1] @ data.Q) + dx2[-1] @ data.P + np.sum((u - u_ref) ** 2 @ data.R))


def clearances(clearance: Any, p: np.ndarray, t_s: np.ndarray, speed_mps: float,
               reach_m: float) -> np.ndarray:
    """Each candidate's least signed distance (m, capped at ``reach_m``): chords and ray.

    ``p``: positions (C, N + 1, 3); ``t_s``: their scene times (N + 1,); the ray goes on
    along the last chord at ``speed_mps`` (the final node's airspeed).
    """
    segs, owner = [], []
    for c, q in enumerate(p):
        last = q[-1] - q[-2]
        ray = clearance.ray_segments(q[-1], speed_mps * last / np.linalg.norm(last),
                                     float(t_s[-1]), reach_m)
        for part in (Segments.path(q, t_s), ray):
            segs.append(part)
            owner.append(np.full(len(part), c))
    seg = Segments(*(np.concatenate([getattr(s, a) for s in segs])
                     for a in ("a", "b", "t_a", "t_b")))
    dist = np.minimum(clearance.nearest(seg, reach_m).distance_m, reach_m)
    out = np.full(len(p), reach_m)
    np.minimum.at(out, np.concatenate(owner), dist)
    return out


def scene_index(problem: Any) -> Any:
    """The problem's scene indexed for distances: the backstop's where the loop holds one.

    Else the scene's PVs read from their records (their canonical atoms), once per scene:
    a guess needs no independent reading of the scenario's files (the backstop's takes
    2.3 s on the 5,114 buildings of manhattan-midtown, this 0.8 s with the index).
    """
    held = problem._backstop
    if held is not None and held[0] is problem.scene.pvs:
        return held[1].clearance
    cached = getattr(problem, "_detour_index", None)
    if cached is None or cached[0] is not problem.scene.pvs:
        regions = [from_record(pv.to_record()) for pv in problem.scene.pvs]
        cached = problem._detour_index = (problem.scene.pvs, Clearance(regions))
    return cached[1]


def best_detour(problem: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, str] | None:
    """A problem's detour from its x(t0): nodes, inputs, terminal input, name.

    None when the reference clears (it costs nothing), or when no candidate does.

    Checked against the regions of the problem's scene (:func:`scene_index`), once per
    state (the guess asks for it again in every round of a solve).
    """
    index = scene_index(problem)
    at = (problem.x0.tobytes(), problem.u0.tobytes(), problem.t0_s)
    cached = getattr(problem, "_detour_at", None)
    if cached is not None and cached[0] == at and cached[1] is index:
        return cached[2]
    d = problem.scene
    t = np.arange(d.N + 1) * d.dt_s
    names, p = paths(problem.x_ref, t, max(d.x_lb[2], d.xN_lb[2]), min(d.x_ub[2], d.xN_ub[2]))
    margin = float(d.margin_m)

    def clear(q: np.ndarray) -> np.ndarray:
        return clearances(index, q, problem.t0_s + t, float(problem.x_ref[-1, 5]),
                          margin + REACH_M) >= margin + PAD_M

    out = None
    # the reference costs nothing: when it clears, it is the detour, and nothing else is
    # checked; else the candidates are checked in order of cost, a batch at a time, up to
    # the first batch with one that clears
    if not clear(problem.x_ref[None, :, :3])[0]:
        flown = [flown_as(q, t, problem.x_ref, problem.u_ref, d.u_lb, d.u_ub) for q in p]
        order = np.argsort([cost(d, problem.x_ref, problem.u_ref, x, u) for x, u in flown],
                           kind="stable")
        for start_at in range(0, len(order), BATCH):
            batch = order[start_at:start_at + BATCH]
            ok = batch[clear(p[batch])]
            if ok.size:
                x, u = flown[ok[0]]
                out = (x, u, u[-1].copy(), names[ok[0]])
                break
    problem._detour_at = (at, index, out)
    return out


def apply_detour(problem: Any) -> str:
    """Start a problem's model at its detour, with separating duals; the guess's label.

    ``detour:NAME``, or ``detour:reference`` (the reference, duals at zero) where the
    reference clears or no candidate does.
    """
    from avoidopt import ocp
    from avoidopt.ocp.initial import apply_separating_duals

    found = best_detour(problem)
    if found is None:
        ocp.apply_reference(problem.model)
        return "detour:reference"
    x, u, u_f, name = found
    ocp.apply_trajectory(problem.model, x, u, u_f)
    apply_separating_duals(problem.model, problem.model_data)
    return f"detour:{name}"


def cover_path(problem: Any, rounds: tuple, nodes: np.ndarray | None, what: str) -> tuple:
    """Widen a problem's active set about a guess's ``nodes`` (N + 1, 6) too (None: none).

    Returns the culling's rounds: the PVs that join (if any) are one more round of
    ``rounds``. ``what`` names the guess in the reason for a rebuild.
    """
    if problem.culling.corridor_m is None or nodes is None:
        return rounds
    before = problem.model_pv_names
    culling = problem._cull(before, (nodes,))
    joined = tuple(pv.name for pv in culling.kept if pv.name not in before)
    if joined:
        rounds = (*rounds, joined)
        problem.culling = replace(culling, added=problem.culling.added, rounds=rounds)
        problem._place(problem.culling.kept, f"{what} passing near culled PVs")
    return rounds


def cover_guess(problem: Any, guess: Any, rounds: tuple) -> tuple:
    """Widen a problem's active set about its escape or detour guess; the culling's rounds."""
    from avoidopt.control.backstop import best_escape
    from avoidopt.guess import Escape

    if isinstance(guess, Escape):
        return cover_path(problem, rounds, best_escape(problem)[0], "the escape guess")
    found = best_detour(problem)
    return cover_path(problem, rounds, None if found is None else found[0], "the detour guess")
