"""The certificate of a result record: independent checks, nothing shared with the optimiser.

What is checked (every part is in ``passed``):

* ``nodes``, ``terminal_ray``: the gauge of every recorded PV at the nodes and along the
  terminal ray (from the record's canonical atoms; left out with ``scenario``);
* ``clearance``: the exact Euclidean distance (m, cvxpy) from every PV to every chord
  between nodes, less how far the true path strays from that chord, and to the terminal
  ray, against the clearance asked for. With ``scenario`` the PVs are rebuilt from the
  scenario file itself (all of them, culled or not) and the record's PV list is not trusted;
* ``steady``: steady flight under the terminal input (Eq. 21: gamma_dot = chi_dot = V_dot =
  0), without which the terminal ray is not the path flown after the horizon;
* ``defect``: every interval's integrator defect within the bound the record claims (when
  its clearance counted one: ``safety.between_nodes``);
* ``between_nodes``: the gauges along the re-integrated path (``enforced`` says whether
  the optimiser constrained the chords; the path must stay out either way);
* ``limits``: initial state, discrete dynamics, bounds and rates;
* ``scenario`` (with a scenario): every PV of the scenario is in the record, the record's
  initial state and horizon are the scenario's, and every imported building is where the
  raw footprint file puts it by the verifier's own projection (``placement``,
  :mod:`~avoidopt.verify.placement`);
* ``summary`` (a dense scene's record, which sums up the PVs far from its plan): alone, it
  fails; with a scenario, the PVs the record does not list must be exactly the summarised
  ones and as far as it claims (:mod:`~avoidopt.verify.summary`).

The equations of motion, the gauges and the PV sets are the verifier's own
(:mod:`~avoidopt.verify.eom`, :mod:`~avoidopt.verify.gauge`, :mod:`~avoidopt.verify.regions`).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.verify import regions as rg
from avoidopt.verify import summary, terrain
from avoidopt.verify.clearance import chord_distances, ray_distance
from avoidopt.verify.continuous import Flown, aircraft_of, between_nodes, fly
from avoidopt.verify.distance import distances
from avoidopt.verify.envelope import scenario_limits
from avoidopt.verify.flown_limits import (
    check_flown_limits,
    record_limits,
    scenario_episode_limits,
)
from avoidopt.verify.gauge import GAUGE_TOL, pv_gauge, ray_min_gauge
from avoidopt.verify.limits import check_limits
from avoidopt.verify.placement import check_placement
from avoidopt.verify.summary import summarises
from avoidopt.verify.terminal import steady

CLEARANCE_TOL_M = 0.01
"""Allowed shortfall (m) of a clearance: the optimiser's constraint tolerance in metres
(1e-6 in gauge units over the gauge's Lipschitz constant) and the conic solver's accuracy."""
DEFECT_TOL_M = 1e-3
"""Allowed excess (m) of an interval's defect over the recorded bound."""
EXACT_WITHIN_M = 20.0
"""PVs whose lower bound (bounding ball, separating faces) keeps farther than the margin
plus this (m) from the plan get that bound instead of an exact distance: a conic program
each (about 12 ms) for every building of a district flown over would take seconds (the
Buea campus at 60 m over 15 m roofs: 1,230 programs, 15 s; with the faces' bound, none)."""


RAY_FAR_GAUGE = 2.0
"""A PV whose bounding ball gives a gauge of at least this along the whole terminal ray
is recorded with that bound (``exact: false``) instead of the ray's searched minimum."""


def _ray_gauge_bound(pv: dict[str, Any], p: np.ndarray, v: np.ndarray, t_s: float,
                     radius_m: float) -> float:
    """A lower bound on the gauge along the ray ``p + s (v - v_pv)``, s >= 0, of a PV.

    The PV lies within ``radius_m`` of its centre, so a point at distance ``D`` from the
    centre has gauge at least ``D / radius_m``: the bound is the ray's closest approach
    to the centre over the radius (0 when the radius is unknown).
    """
    if not np.isfinite(radius_m) or radius_m <= 0.0:
        return 0.0
    vel = np.asarray(pv.get("velocity", [0.0, 0.0, 0.0]), float)
    d = np.asarray(p, float) - (np.asarray(pv["center"], float) + t_s * vel)
    w = np.asarray(v, float) - vel
    ww = float(w @ w)
    s = max(0.0, -float(d @ w) / ww) if ww > 0.0 else 0.0
    return float(np.linalg.norm(d + s * w) / radius_m)


def check_record(record: dict[str, Any], tol: float = GAUGE_TOL,
                 radii: dict[str, float] | None = None) -> dict[str, Any]:
    """Check every node and the terminal ray of a record against every recorded PV.

    ``radii`` (m, by name): a ball about each recorded centre holding the PV (the
    verifier's regions of the record); a PV whose ball keeps the whole ray at a gauge of
    :data:`RAY_FAR_GAUGE` or more gets that bound, not a search (10,000 buildings: 8 s).

    Returns:
        ``{"nodes": {...}, "terminal_ray": {...}, "passed": bool}`` with, per PV, the
        smallest node gauge and the smallest gauge along the terminal ray (``exact``:
        searched, or the bound).
    """
    tr = record["trajectory"]
    t = np.asarray(tr["t"], float)
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]])
    v_N = _velocity(np.array([tr[k][-1] for k in ("gamma", "chi", "V")]))
    nodes, ray = {}, {}
    for pv in record["prohibited_volumes"]:
        g = pv_gauge(pv, p, t)
        nodes[pv["name"]] = {"min_gauge": float(g.min()), "node": int(g.argmin()),
                             "passed": bool(g.min() >= 1.0 - tol)}
        r = _ray_gauge_bound(pv, p[-1], v_N, float(t[-1]),
                             (radii or {}).get(pv["name"], float("inf")))
        exact = bool(r < RAY_FAR_GAUGE)
        if exact:
            r = ray_min_gauge(pv, p[-1], v_N, t0_s=float(t[-1]))
        ray[pv["name"]] = {"min_gauge": r, "exact": exact, "passed": bool(r >= 1.0 - tol)}
    passed = all(v["passed"] for v in nodes.values()) and all(v["passed"] for v in ray.values())
    return {"tolerance": tol, "nodes": nodes, "terminal_ray": ray, "passed": passed}


def _velocity(angles: np.ndarray) -> np.ndarray:
    """Inertial velocity (m/s) from flight-path angle, heading (rad) and airspeed (m/s)."""
    g, c, V = angles
    return V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])


def _segment_lower_bound(region: rg.Region, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Lower bound (m) on the distance from the region to each segment.

    The better of the bounding ball's and the separating faces'
    (:meth:`~avoidopt.verify.regions.Region.segment_bound`: over a flat roof, the height
    above it).
    """
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    lam = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    ball = np.linalg.norm(a + lam[:, None] * d, axis=1) - region.radius_m
    return np.maximum(ball, region.segment_bound(a, b))


def _chord_distances(region: rg.Region, a: np.ndarray, e: np.ndarray, margin_m: float
                     ) -> tuple[np.ndarray, np.ndarray, bool, str]:
    """``(distance (m), closest lam, exact, method)`` of the segments ``a + lam e``.

    The bound (bounding ball, separating faces) where it keeps farther than the margin
    plus :data:`EXACT_WITHIN_M`; else the exact distance (cvxpy); where the conic solver
    fails, a bound that falls short is no verdict: the closed forms of
    :func:`~avoidopt.verify.clearance.chord_distances` (exact to 6e-7 of a chord's length
    for boxes, prisms, cylinders and hemispheres; a lower bound for the rest).
    """
    bound = _segment_lower_bound(region, a, a + e)
    if float(bound.min()) > margin_m + EXACT_WITHIN_M:
        return bound, np.zeros(len(a)), False, "bound"
    d = distances(region, a, e)
    if d.solved:
        return d.distance_m, d.lam, True, "conic"
    found, closed = chord_distances(region, a, a + e)
    return (np.maximum(found, bound), np.zeros(len(a)), closed,
            "closed form" if closed else "lower bound")


def clearance(regions: list[rg.Region], record: dict[str, Any], flown: Flown,
              margin_m: float, tol_m: float = CLEARANCE_TOL_M) -> dict[str, Any]:
    """Distances (m) from every region to the plan: chords, true path and terminal ray.

    ``path_m`` is the chord distance less the true path's deviation from the chord in that
    interval, a lower bound on the distance of the flown path. It is checked whatever the
    record says of its own safety settings: a node-only plan that cuts a corner fails.
    """
    tr = record["trajectory"]
    t = float(record.get("t0_s", 0.0)) + np.asarray(tr["t"], float)
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]])
    v_N = _velocity(np.array([tr[k][-1] for k in ("gamma", "chi", "V")]))
    out = {}
    for region in regions:
        rel = region.offsets(p, t)
        a, e = rel[:-1], rel[1:] - rel[:-1]
        w = v_N - region.velocity
        miss = (np.linalg.norm(rel[-1] + max(0.0, -float(rel[-1] @ w) / max(float(w @ w), 1e-300))
                               * w) - region.radius_m)
        seg, lam, chords_exact, chord_method = _chord_distances(region, a, e, margin_m)
        path = seg - flown.deviation_m
        ray_method, ray_exact = "ball bound", False
        if miss <= margin_m + EXACT_WITHIN_M:
            r = distances(region, rel[-1], w, half_line=True)
            if r.solved:
                ray_m, ray_method, ray_exact = float(r.distance_m[0]), "conic", True
            else:  # a bound that falls short is no verdict: the closed-form search instead
                ray_m, ray_exact = ray_distance(region, p[-1], v_N, float(t[-1]),
                                                margin_m + EXACT_WITHIN_M)
                ray_method = "closed form" if ray_exact else "lower bound"
        else:
            ray_m = float(miss)
        k = int(np.argmin(path))
        where_t = float(t[k] + lam[k] * (t[min(k + 1, len(t) - 1)] - t[k]))
        worst = min(float(path[k]), ray_m)
        # exact when the part that gives the least is: the other's bound is above it
        exact = ray_exact if ray_m < path[k] else chords_exact
        out[_key(out, region.name)] = {
            "chords_m": float(seg.min()), "chord_method": chord_method, "path_m": float(path[k]),
            "ray_m": ray_m, "ray_method": ray_method, "min_m": worst, "exact": bool(exact),
            "where": "terminal ray" if ray_m < path[k] else
            f"interval {k}, t = {where_t - t[0]:.2f} s",
            "passed": bool(worst >= margin_m - tol_m)}
    achieved = min((v["min_m"] for v in out.values()), default=float("inf"))
    return {"margin_m": margin_m, "tolerance_m": tol_m, "achieved_m": achieved, "pvs": out,
            "passed": all(v["passed"] for v in out.values())}


def _key(out: dict[str, Any], name: str) -> str:
    """``name``, or ``name #k`` when a result is already kept under it: none is overwritten."""
    key, k = name, 2
    while key in out:
        key, k = f"{name} #{k}", k + 1
    return key


def duplicate_names(record: dict[str, Any]) -> list:
    """Names two or more of a record's PVs share (results are kept by name)."""
    counts = Counter(pv.get("name") for pv in record["prohibited_volumes"])
    return sorted((n for n, c in counts.items() if c > 1), key=str)


def asked_margin(value: Any) -> float | None:
    """A recorded clearance asked for (m), or None when it is missing, not a number or < 0."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and value >= 0
    return float(value) if ok and np.isfinite(value) else None


def _record_checks(record: dict[str, Any]) -> dict[str, Any]:
    """What a record must be to be checked at all: one entry per PV name, one input per node.

    Results are kept by PV name: a second PV of the same name would hide the first.
    """
    dup = duplicate_names(record)
    tr = record["trajectory"]
    n = len(tr["t"])
    ragged = [k for k, v in tr.items() if isinstance(v, list) and len(v) != n]
    u_f = np.asarray(record.get("terminal_input", []), float).ravel()
    last = np.array([tr[k][-1] for k in ("alpha", "mu", "throttle")], float)
    # the steady-flight check uses terminal_input: it must be the input of the last node
    u_f_ok = u_f.shape == (3,) and bool(np.all(np.abs(u_f - last)
                                               <= 1e-9 * np.maximum(1.0, np.abs(last))))
    return {"duplicate_pv_names": dup, "ragged_columns": ragged,
            "terminal_input_is_last_input": u_f_ok,
            "passed": not dup and not ragged and u_f_ok}


def _scenario_checks(record: dict[str, Any], sc: Any, regions: list[rg.Region]) -> dict:
    names = {pv["name"] for pv in record["prohibited_volumes"]}
    missing = [r.name for r in regions if r.name not in names]
    # a dense scene's record: the PVs it leaves out are the summary part's to judge
    summarised, missing = (len(missing), []) if summarises(record) else (0, missing)
    x0 = sc.initial_state.as_array()
    x_rec = np.array([record["trajectory"][k][0] for k in ("xc", "yc", "zc", "gamma", "chi",
                                                         "V")])
    # the scenario says where a plan starts: at its own start, at time 0 (a later cycle's
    # plan starts where the episode had flown, which the scenario cannot tell)
    t0 = record.get("t0_s", 0.0)
    first = isinstance(t0, int | float) and float(t0) == 0.0
    x0_ok = first and bool(np.all(np.abs(x_rec - x0) <= 1e-6 * np.maximum(1, np.abs(x0))))
    h = record["horizon"]
    t = np.asarray(record["trajectory"]["t"], float)
    dt = sc.horizon.dt_s
    horizon_ok = (int(h["N"]) == sc.horizon.N and h["integrator"] == sc.horizon.integrator
                  and abs(float(h["dt_s"]) - dt) <= 1e-12 * dt and len(t) == sc.horizon.N + 1
                  and bool(np.all(np.abs(t - dt * np.arange(len(t))) <= 1e-9 * dt)))
    placed = check_placement(sc, regions)
    return {"file": sc.source, "pvs": len(regions), "missing_from_record": missing,
            "summarised": summarised,
            "initial_state_matches": x0_ok, "horizon_matches": bool(horizon_ok),
            "placement": placed,
            "passed": not missing and x0_ok and bool(horizon_ok) and placed["passed"]}


def certify(record: dict[str, Any], tol: float = GAUGE_TOL, scenario: str | None = None
            ) -> dict[str, Any]:
    """The full certificate of a record (see the module); ``scenario``: a scenario file.

    With a scenario file, the PVs, the aircraft data and the clearance asked for come from
    it, not from the record.
    """
    safety = record.get("safety", {})
    chords = bool(safety.get("between_nodes", False))
    if scenario is not None:
        regions, sc = rg.from_scenario(scenario)
        aircraft = sc.aircraft_data.model_dump(mode="json")
        margin = (float(sc.safety.margin_m) if sc.safety.margin_m is not None
                  else 0.5 * float(aircraft["wing_span_m"]))
        cert: dict[str, Any] = {"tolerance": tol,
                                "scenario": _scenario_checks(record, sc, regions)}
    else:
        t0 = float(record.get("t0_s", 0.0))
        regions = [rg.from_record(pv, t0) for pv in record["prohibited_volumes"]]
        aircraft = aircraft_of(record)
        asked = asked_margin(safety.get("margin_m"))
        cert = check_record(record, tol, {r.name: r.radius_m for r in regions})
        # a clearance asked for is part of the claim: missing or negative, nothing is shown
        cert["margin"] = {"margin_m": safety.get("margin_m"), "passed": asked is not None}
        margin = 0.0 if asked is None else asked
        if summarises(record):  # PVs the record does not hold cannot be checked from it
            cert["summary"] = summary.alone(record)
    cert["record"] = _record_checks(record)
    flown = fly(record, aircraft)
    cert["clearance"] = clearance(regions, record, flown, margin)
    if scenario is not None and summarises(record):
        listed = {pv["name"] for pv in record["prohibited_volumes"]}
        cert["summary"] = summary.against_scenario(
            record, [r.name for r in regions if r.name not in listed],
            {n: v["min_m"] for n, v in cert["clearance"]["pvs"].items()}, margin)
    if scenario is not None and sc.terrain is not None:  # the raw raster, read by the verifier
        cert["terrain"] = terrain.check_record(sc.terrain, Path(sc.source).parent, record,
                                               flown.deviation_m, margin, CLEARANCE_TOL_M)
    cert["steady"] = steady(record, aircraft, None if scenario is None
                            else min(0.0, float(sc.bounds.z_min_m)))
    bound = safety.get("defect_m")
    worst = float(flown.defect_m.max(initial=0.0))
    cert["defect"] = {"max_node_defect_m": worst, "bound_m": bound,
                      "passed": (not chords) or bound is None or worst <= bound + DEFECT_TOL_M}
    if scenario is None:
        cert["between_nodes"] = between_nodes(record, tol, flown)
        cert["between_nodes"]["enforced"] = chords
    if scenario is not None:  # the scenario's own limits, computed here: not the record's
        try:
            cert["limits"] = check_limits(record, aircraft, scenario_limits(sc))
        except ValueError as exc:
            cert["limits"] = {"passed": False, "reason": str(exc)}
    elif "limits" in record:
        cert["limits"] = check_limits(record, aircraft)
    else:  # the bounds, rates and start a plan was held to are part of what it claims
        cert["limits"] = {"passed": False, "reason": "the record has no limits"}
    parts = [cert.get("passed", True), cert["clearance"]["passed"], cert["steady"]["passed"],
             cert["defect"]["passed"], cert["record"]["passed"]]
    parts += [cert[k]["passed"] for k in ("margin", "between_nodes", "limits", "scenario",
                                          "summary", "terrain") if k in cert]
    cert["passed"] = bool(all(parts))
    return cert


def flown_clearance_m(record: dict[str, Any]) -> float | None:
    """Lower bound (m) on the distance of an episode's flown samples from its recorded PVs.

    Below zero: a sample is inside a PV by at least that much. None without PVs.
    """
    f = record["flown"]
    t = np.asarray(f["t"], float)
    p = np.column_stack([f["xc"], f["yc"], f["zc"]])
    out = [float(np.min(r.excess(r.offsets(p, t))))
           for r in (rg.from_record(pv) for pv in record["prohibited_volumes"])]
    return min(out, default=None)


EPISODE_DEFECT_TOL_M = 0.05
"""Allowed distance (m) between a sample and the verifier's own flight to its time from the
sample before under that sample's recorded input, beyond the wind's drift over the gap.
(Under perfect tracking a plan's nodes restart the flight: 0.009 m at most on the
shipped episodes, their own integrator defect.)"""
SAMPLE_GAP_TOL = 1e-6
"""Relative excess over the sampling step allowed between consecutive samples."""


def _episode_settings(record: dict[str, Any], sc: Any) -> tuple[dict[str, Any], float | None,
                                                                 dict[str, Any]]:
    """``(simulation settings, margin (m) or None, aircraft)``: the scenario's, else ours."""
    if sc is not None:
        aircraft = sc.aircraft_data.model_dump(mode="json")
        asked = (float(sc.safety.margin_m) if sc.safety.margin_m is not None
                 else 0.5 * float(aircraft["wing_span_m"]))
        sim = sc.simulation.model_dump(mode="json")
    else:
        aircraft = aircraft_of(record)
        asked = asked_margin((record.get("safety") or {}).get("margin_m"))
        sim = record.get("simulation") or {}
    if asked is None:
        return sim, None, aircraft
    # the wingtips: a larger margin_m is the planner's allowance (for tracking error, say)
    return sim, min(asked, 0.5 * float(aircraft["wing_span_m"])), aircraft


def _episode_timing(t: np.ndarray, sim: dict[str, Any]) -> dict[str, Any]:
    """Samples from 0 to the episode's end, increasing, never farther apart than the step."""
    step = float(sim.get("sample_s", 0.0) or 0.0)
    end = float(sim.get("duration_s", 0.0) or 0.0)
    gaps = np.diff(t)
    gap = float(gaps.max(initial=0.0))
    ok = (len(t) >= 2 and step > 0 and abs(float(t[0])) <= 1e-9 and bool(np.all(gaps > 0))
          and gap <= step * (1 + SAMPLE_GAP_TOL) + 1e-9 and float(t[-1]) >= end - 1e-6)
    return {"samples": len(t), "first_s": float(t[0]) if len(t) else None,
            "last_s": float(t[-1]) if len(t) else None, "largest_gap_s": gap,
            "sample_s": step, "duration_s": end, "passed": bool(ok)}


def check_episode(record: dict[str, Any], tol: float = GAUGE_TOL, scenario: str | None = None
                  ) -> dict[str, Any]:
    """An ``episode.json``: its flown samples and the path between them.

    * ``flown``: the gauge of every recorded PV at every sample (moving PVs where they are);
    * ``timing``: samples from 0 to the episode's end, never farther apart than the
      sampling step (the scenario's with ``scenario``);
    * ``dynamics``: each sample is where the verifier's own equations of motion take the
      sample before under its recorded input, in the tracking settings' wind and with
      their thrust factor, to :data:`EPISODE_DEFECT_TOL_M`;
    * ``limits``: every sample's input within the bounds, its changes within the rates,
      the path above the ground and an override within the altitude bounds
      (:mod:`avoidopt.verify.flown_limits`);
    * ``clearance``: the exact distance (m, cvxpy) from every PV (the scenario's with
      ``scenario``, else the record's) to the chords between samples, less how far the
      integrated path strays from them and the dynamics mismatch, against the clearance
      the aircraft needs: half its wing span, or ``safety.margin_m`` if smaller (the
      scenario's, else the record's; a larger margin is the planner's allowance);
    * ``start`` (with ``scenario``): the first sample is the scenario's initial state;
    * ``placement`` (with ``scenario``): every imported building where its raw footprint
      puts it (:mod:`~avoidopt.verify.placement`).
    """
    sc = None
    if scenario is not None:
        regions, sc = rg.from_scenario(scenario)
    else:
        regions = [rg.from_record(pv) for pv in record["prohibited_volumes"]]
    sim, margin, aircraft = _episode_settings(record, sc)
    f = record["flown"]
    t = np.asarray(f["t"], float)
    p = np.column_stack([f["xc"], f["yc"], f["zc"]])
    pvs = {}
    for pv in record["prohibited_volumes"]:
        g = pv_gauge(pv, p, t)
        k = int(np.argmin(g))
        pvs[pv["name"]] = {"min_gauge": float(g[k]), "t_s": float(t[k]),
                           "passed": bool(g[k] >= 1.0 - tol)}
    dup = duplicate_names(record)
    out: dict[str, Any] = {"tolerance": tol, "samples": len(t), "flown": pvs,
                           "duplicate_pv_names": dup}
    out["timing"] = _episode_timing(t, sim)
    keys = ("t", "xc", "yc", "zc", "gamma", "chi", "V", "alpha", "mu", "throttle")
    tracking = sim.get("tracking") or {}
    wind = np.asarray(tracking.get("wind_mps", [0.0, 0.0, 0.0]), float)
    factor = float(tracking.get("thrust_factor", 1.0))
    # the true aircraft of the episode: in the scenario's wind, with its engine
    flown = fly({"trajectory": {k: f[k] for k in keys}}, aircraft, wind, factor)
    k = int(np.argmax(flown.defect_m)) if len(t) > 1 else 0
    out["dynamics"] = {"max_mismatch_m": float(flown.defect_m.max(initial=0.0)),
                       "where": f"sample {k}, t = {t[k]:.2f} s" if len(t) > 1 else "",
                       "tolerance_m": EPISODE_DEFECT_TOL_M, "wind_mps": wind.tolist(),
                       "thrust_factor": factor,
                       "passed": bool(np.all(flown.defect_m <= EPISODE_DEFECT_TOL_M))}
    lim = scenario_episode_limits(sc) if sc is not None else record_limits(record)
    horizon = record.get("horizon") or {}
    out["limits"] = check_flown_limits(record, lim, float(sim.get("cycle_s", 1.2) or 1.2),
                                       float(horizon.get("dt_s", 0.4) or 0.4))
    out["clearance"] = _episode_clearance(regions, p, t, flown, margin)
    if sc is not None and sc.terrain is not None:  # the ground, from the raster
        out["terrain"] = terrain.check(sc.terrain, Path(sc.source).parent, p,
                                       flown.deviation_m + flown.defect_m, np.zeros(3),
                                       margin or 0.0, CLEARANCE_TOL_M)
    if sc is not None:
        x0 = sc.initial_state.as_array()
        x_f = np.array([f[s][0] for s in ("xc", "yc", "zc", "gamma", "chi", "V")], float)
        out["start"] = {"max_difference": float(np.max(np.abs(x_f - x0))),
                        "passed": bool(np.all(np.abs(x_f - x0)
                                              <= 1e-6 * np.maximum(1.0, np.abs(x0))))}
        missing = [r.name for r in regions if r.name not in pvs]
        out["missing_from_record"] = missing
        out["placement"] = check_placement(sc, regions)
    parts = [all(v["passed"] for v in pvs.values()), not dup, out["timing"]["passed"],
             out["dynamics"]["passed"], out["clearance"]["passed"], out["limits"]["passed"]]
    if sc is not None:
        parts += [out["start"]["passed"], not out["missing_from_record"],
                  out["placement"]["passed"], out.get("terrain", {}).get("passed", True)]
    if summarises(record):  # an episode's record is never summarised: one that says so fails
        out["summary"] = {**summary.alone(record), "reason": "an episode record lists every PV"}
        parts.append(False)
    out["passed"] = bool(all(parts))
    return out


def _episode_clearance(regions: list[rg.Region], p: np.ndarray, t: np.ndarray, flown: Flown,
                       margin: float | None, tol_m: float = CLEARANCE_TOL_M) -> dict[str, Any]:
    """Distances (m) from every region to the flown path (its chords, less the strays)."""
    stray = flown.deviation_m + flown.defect_m
    out = {}
    for region in regions:
        rel = region.offsets(p, t)
        a, e = rel[:-1], rel[1:] - rel[:-1]
        seg, _, exact, method = _chord_distances(region, a, e, margin or 0.0)
        path = seg - stray
        k = int(np.argmin(path))
        ok = margin is not None and bool(path[k] >= margin - tol_m)
        out[_key(out, region.name)] = {"min_m": float(path[k]), "t_s": float(t[k]),
                                       "exact": bool(exact), "method": method, "passed": ok}
    achieved = min((v["min_m"] for v in out.values()), default=float("inf"))
    return {"margin_m": margin, "tolerance_m": tol_m, "achieved_m": achieved, "pvs": out,
            "passed": margin is not None and all(v["passed"] for v in out.values())}
