"""The Fig. 7 problem written directly in CasADi, as a user who chose CasADi would write it.

Node-only (no chords between nodes): multiple shooting with RK2 over N = 50 intervals of the
B767 point-mass model, one 250 m dome, node duals ``y_i = H^T w_i`` with ``|w_i| <= 1`` and a
terminal-ray dual ``eta``, steady terminal flight, the same cost, bounds, clearance,
scaling (positions in km, airspeed in hm/s) and Ipopt options as avoidopt's, solved with
``nlpsol("ipopt")``. The numbers (aircraft, bounds, weights, reference, clearance) come
from avoidopt's own resolution of ``scenarios/hemisphere.yaml``, and the equations of
motion from ``avoidopt.aircraft.dynamics`` on CasADi symbols, so that the problem is the
same; the transcription is written by hand here.

``avoidopt bench hemisphere`` runs it as its second baseline; ``python
benchmarks/hemisphere_casadi.py`` prints one run.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

import avoidopt
from avoidopt.aircraft.backend import casadi_backend
from avoidopt.aircraft.dynamics import f, step
from avoidopt.nlp import DEFAULT_OPTIONS
from avoidopt.scenario import load_scenario, scenario_with

SCALE = np.array([1e-3, 1e-3, 1e-3, 1.0, 1.0, 1e-2])
"""Decision variables are the states times this: km, rad and hm/s."""


def transcribe(name: str = "hemisphere") -> dict[str, Any]:
    """The NLP of the scenario's node-only problem, and its bounds and starting point."""
    sc = scenario_with(load_scenario(name), {"safety": {"between_nodes": False}})
    problem = avoidopt.AvoidanceProblem(sc)  # for the numbers only
    d, env = problem.data, problem.envelope
    (pv,) = d.pvs
    H = pv.atoms[0].H
    c = pv.center
    margin = pv.lipschitz * problem.tightening.clearance_m
    N, dt, bk, ac = d.N, d.dt_s, casadi_backend(), d.aircraft
    x_ref, u_ref = d.reference()

    Xs = ca.SX.sym("X", 6, N + 1)  # scaled states
    U = ca.SX.sym("U", 3, N)
    uf = ca.SX.sym("uf", 3)
    W = ca.SX.sym("W", 3, N + 1)  # node duals y_i = H^T w_i
    we = ca.SX.sym("we", 3)  # terminal-ray dual eta = H^T we
    X = Xs / ca.DM(SCALE)
    x_sym, u_sym = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    rhs = ca.Function("f", [x_sym, u_sym], [ca.vertcat(*f(ac, ca.vertsplit(x_sym),
                                                              ca.vertsplit(u_sym), bk))])
    F = ca.Function("F", [x_sym, u_sym], [ca.vertcat(*step(
        lambda x, u: ca.vertsplit(rhs(ca.vertcat(*x), ca.vertcat(*u))),
        ca.vertsplit(x_sym), ca.vertsplit(u_sym), dt, d.integrator))])

    g, lbg, ubg = [], [], []

    def add(expr, lo, up):
        g.append(expr)
        n = expr.shape[0]
        lbg.extend(np.broadcast_to(lo, n))
        ubg.extend(np.broadcast_to(up, n))

    add(Xs[:, 0] - ca.DM(d.x0 * SCALE), 0.0, 0.0)
    for k in range(N):
        add(Xs[:, k + 1] - ca.DM(SCALE) * F(X[:, k], U[:, k]), 0.0, 0.0)
    rate = d.u_rate * dt
    prev = ca.DM(d.u0)
    for k in range(N + 1):
        cur = U[:, k] if k < N else uf
        add(cur - prev, -rate, rate)
        prev = cur
    for k in range(N):
        add(X[3, k + 1] - X[3, k], -d.gamma_rate_rps * dt, d.gamma_rate_rps * dt)
    Ht = ca.DM(H.T)
    for i in range(N + 1):
        y = ca.mtimes(Ht, W[:, i])
        add(ca.dot(X[:3, i] - ca.DM(c), y) - margin, 1.0, np.inf)
        add(ca.sumsqr(W[:, i]), -np.inf, 1.0)
    eta = ca.mtimes(Ht, we)
    gam, chi, V = X[3, N], X[4, N], X[5, N]
    v_N = ca.vertcat(V * ca.cos(gam) * ca.cos(chi), V * ca.cos(gam) * ca.sin(chi),
                     V * ca.sin(gam))
    add(ca.dot(X[:3, N] - ca.DM(c), eta) - margin, 1.0, np.inf)
    add(ca.dot(v_N, eta), 0.0, np.inf)
    add(ca.sumsqr(we), -np.inf, 1.0)
    add(rhs(X[:, N], uf)[3:], 0.0, 0.0)

    dev = (X - ca.DM(x_ref.T)) / ca.DM(d.x_unit)
    cost = sum(float(d.Q[s]) * ca.sumsqr(dev[s, :N]) for s in range(6) if d.Q[s])
    cost += sum(float(d.R[j]) * ca.sumsqr(U[j, :] - ca.DM(u_ref[:, j]).T)
                for j in range(3) if d.R[j])
    cost += sum(float(d.P[s]) * dev[s, N] ** 2 for s in range(6) if d.P[s])

    z = ca.vertcat(ca.vec(Xs), ca.vec(U), uf, ca.vec(W), we)
    lbx = np.concatenate([(env.x_lb * SCALE).ravel(), env.u_lb[:N].ravel(), env.u_lb[N],
                          -np.inf * np.ones(3 * (N + 2))])
    ubx = np.concatenate([(env.x_ub * SCALE).ravel(), env.u_ub[:N].ravel(), env.u_ub[N],
                          np.inf * np.ones(3 * (N + 2))])
    z0 = np.concatenate([(x_ref * SCALE).ravel(), u_ref.ravel(), u_ref[-1],
                         np.zeros(3 * (N + 2))])
    nlp = {"x": z, "f": cost, "g": ca.vertcat(*g)}
    return {"nlp": nlp, "lbx": lbx, "ubx": ubx, "lbg": np.array(lbg), "ubg": np.array(ubg),
            "x0": z0, "options": {**DEFAULT_OPTIONS, **sc.solver.ipopt}}


def solver(name: str = "hemisphere") -> Callable[[], dict[str, Any]]:
    """One ``nlpsol`` built once; each call solves from the reference and says how it went."""
    t = transcribe(name)
    opts = {k: v for k, v in t["options"].items() if k != "sb"}
    nlpsol = ca.nlpsol("handwritten", "ipopt", t["nlp"],
                       {"ipopt": {**opts, "sb": "yes"}, "print_time": False})

    def once() -> dict[str, Any]:
        start = time.perf_counter()
        nlpsol(x0=t["x0"], lbx=t["lbx"], ubx=t["ubx"], lbg=t["lbg"], ubg=t["ubg"])
        elapsed = time.perf_counter() - start
        stats = nlpsol.stats()
        return {"solve_s": elapsed, "iterations": int(stats.get("iter_count", -1)),
                "status": str(stats.get("return_status", "")),
                "variables": int(t["nlp"]["x"].shape[0]),
                "constraints": int(t["nlp"]["g"].shape[0])}

    return once


def solve(repeat: int = 5, name: str = "hemisphere") -> dict[str, Any]:
    """Median solve time (s) and iterations of ``repeat`` solves from the reference."""
    once = solver(name)
    runs = [once() for _ in range(repeat)]
    return {**runs[-1], "solve_s": statistics.median(r["solve_s"] for r in runs)}


if __name__ == "__main__":
    print(json.dumps(solve(), indent=1))
