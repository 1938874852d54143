"""Independent checks of a result record: uses only the record's numbers, no optimiser code.

The gauges are recomputed from the canonical atoms stored in ``result.json``
(``{"norm": ..., "H": ...}`` about ``center``), so a record can be checked on its own.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

GAUGE_TOL = 1e-6
"""Allowed shortfall of a gauge below 1 (Ipopt's constraint tolerance and bound relaxation)."""


def atom_gauge(norm: str, H: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Gauge of offsets ``d`` (..., 3) for one atom given by its norm name and matrix."""
    hd = d @ np.asarray(H, float).T
    if norm == "halfspace":
        return np.maximum(hd.max(axis=-1), 0.0)
    order = np.inf if norm == "inf" else float(norm)
    return np.linalg.norm(hd, ord=order, axis=-1)


def pv_gauge(pv: dict[str, Any], p: np.ndarray, t_s: np.ndarray | float = 0.0) -> np.ndarray:
    """Gauge of positions ``p`` (..., 3) against a recorded PV at times ``t_s``."""
    c = np.asarray(pv["center"], float)
    v = np.asarray(pv.get("velocity", [0.0, 0.0, 0.0]), float)
    t = np.asarray(t_s, float)[..., None]
    d = np.asarray(p, float) - (c + t * v)
    return np.max([atom_gauge(a["norm"], np.asarray(a["H"]), d) for a in pv["atoms"]], axis=0)


def ray_min_gauge(pv: dict[str, Any], p: np.ndarray, v: np.ndarray, t0_s: float = 0.0,
                  horizon_s: float = 3600.0) -> float:
    """Smallest gauge along ``p + s v`` relative to the (possibly moving) PV, s in [0, horizon].

    The gauge along a ray is convex in ``s`` for a fixed PV and for a PV moving at constant
    velocity (the relative offset is affine in ``s``): a geometric grid brackets the
    minimum and a bounded scalar search refines it.
    """
    c = np.asarray(pv["center"], float) + t0_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    w = np.asarray(v, float) - np.asarray(pv.get("velocity", [0, 0, 0]), float)
    fixed = {**pv, "center": c.tolist(), "velocity": [0.0, 0.0, 0.0]}

    def phi(s: float) -> float:
        return float(pv_gauge(fixed, np.asarray(p, float) + s * w))

    grid = np.concatenate([[0.0], np.geomspace(1e-6 * horizon_s, horizon_s, 400)])
    vals = pv_gauge(fixed, np.asarray(p, float) + grid[:, None] * w)
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(phi, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12 * max(hi, 1.0)})
    return float(min(vals[k], res.fun))


def check_record(record: dict[str, Any], tol: float = GAUGE_TOL) -> dict[str, Any]:
    """Check every node and the terminal ray of a record against every recorded PV.

    Returns:
        ``{"nodes": {...}, "terminal_ray": {...}, "passed": bool}`` with, per PV, the
        smallest node gauge and the smallest gauge along the terminal ray.
    """
    tr = record["trajectory"]
    t = np.asarray(tr["t"], float)
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]])
    gam, chi, V = (float(tr[k][-1]) for k in ("gamma", "chi", "V"))
    v_N = V * np.array([np.cos(gam) * np.cos(chi), np.cos(gam) * np.sin(chi), np.sin(gam)])
    nodes, ray = {}, {}
    for pv in record["prohibited_volumes"]:
        g = pv_gauge(pv, p, t)
        nodes[pv["name"]] = {"min_gauge": float(g.min()), "node": int(g.argmin()),
                             "passed": bool(g.min() >= 1.0 - tol)}
        r = ray_min_gauge(pv, p[-1], v_N, t0_s=float(t[-1]))
        ray[pv["name"]] = {"min_gauge": r, "passed": bool(r >= 1.0 - tol)}
    passed = all(v["passed"] for v in nodes.values()) and all(v["passed"] for v in ray.values())
    return {"tolerance": tol, "nodes": nodes, "terminal_ray": ray, "passed": passed}


def certify(record: dict[str, Any], tol: float = GAUGE_TOL) -> dict[str, Any]:
    """The full certificate of a record.

    Nodes, terminal ray, the path between nodes, and the initial state, dynamics, bounds
    and rates (``limits``).

    ``passed`` covers the path between nodes when the record says it was enforced
    (``safety.between_nodes``); otherwise that figure is reported for information.
    """
    from avoidopt.verify.continuous import between_nodes
    from avoidopt.verify.limits import check_limits

    cert = check_record(record, tol)
    cert["between_nodes"] = between_nodes(record, tol)
    enforced = bool(record.get("safety", {}).get("between_nodes", False))
    cert["between_nodes"]["enforced"] = enforced
    passed = cert["passed"] and (cert["between_nodes"]["passed"] or not enforced)
    if "limits" in record:
        cert["limits"] = check_limits(record)
        passed = passed and cert["limits"]["passed"]
    cert["passed"] = bool(passed)
    return cert


def check_episode(record: dict[str, Any], tol: float = GAUGE_TOL) -> dict[str, Any]:
    """The flown samples of an ``episode.json`` against every recorded PV.

    Moving PVs are placed where they are at each sample's time.
    """
    f = record["flown"]
    t = np.asarray(f["t"], float)
    p = np.column_stack([f["xc"], f["yc"], f["zc"]])
    pvs = {}
    for pv in record["prohibited_volumes"]:
        g = pv_gauge(pv, p, t)
        k = int(np.argmin(g))
        pvs[pv["name"]] = {"min_gauge": float(g[k]), "t_s": float(t[k]),
                           "passed": bool(g[k] >= 1.0 - tol)}
    return {"tolerance": tol, "samples": len(t), "flown": pvs,
            "passed": all(v["passed"] for v in pvs.values())}
