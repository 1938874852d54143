"""Continuous-time check: the true path between nodes, integrated with the verifier's own model.

The optimiser constrains the nodes and the chords between them; between nodes the aircraft
flies the equations of motion under the piecewise-constant inputs. Each interval is
re-integrated from the recorded node state with :class:`avoidopt.verify.eom.PointMass`
(RK4 at a fine step; no optimiser or ``aircraft`` code), which gives the integrator defect
of every interval, how far the true path strays from the chord, and the smallest gauge of
every recorded PV along the way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from avoidopt.aircraft.data import load_aircraft  # model data files only, no model code
from avoidopt.verify.eom import PointMass
from avoidopt.verify.gauge import GAUGE_TOL, pv_gauge

SAMPLES_PER_INTERVAL = 40
"""Points per interval at which the integrated path is checked."""
STATES = ("xc", "yc", "zc", "gamma", "chi", "V")
INPUTS = ("alpha", "mu", "throttle")


def aircraft_of(record: dict[str, Any]) -> dict[str, Any]:
    """The aircraft data a record was solved with (records before it was stored: by id)."""
    if isinstance(record.get("aircraft"), dict):
        return record["aircraft"]
    return load_aircraft(record["scenario"]["aircraft"]).model_dump(mode="json")


@dataclass(frozen=True)
class Flown:
    """The true path of every interval of a record.

    Attributes:
        t_s: Sample times (N, S + 1), s from t0.
        path: States (N, S + 1, 6) along each interval, from its recorded start node.
        defect_m: (N,) distance between each interval's true end and the next node.
        deviation_m: (N,) largest distance between the true path and the chord of the
            interval's nodes (at the same time along the interval).
    """

    t_s: np.ndarray
    path: np.ndarray
    defect_m: np.ndarray
    deviation_m: np.ndarray


def fly(record: dict[str, Any], aircraft: dict[str, Any] | None = None,
        wind_mps: np.ndarray | None = None, thrust_factor: float = 1.0) -> Flown:
    """Integrate every interval of a record from its start node under its input.

    With ``wind_mps`` (3,) and ``thrust_factor``: in that wind, with that engine (the true
    aircraft of an episode's tracking settings).
    """
    model = PointMass(aircraft or aircraft_of(record))
    tr = record["trajectory"]
    t = np.asarray(tr["t"], float)
    x = np.column_stack([tr[k] for k in STATES])
    u = np.column_stack([tr[k] for k in INPUTS])
    s = np.linspace(0.0, 1.0, SAMPLES_PER_INTERVAL + 1)
    dt = np.diff(t)
    # every interval at once: (N, 6) states, the same number of RK4 steps each
    paths = model.flow(x[:-1], u[:-1], dt[:, None], SAMPLES_PER_INTERVAL,
                       wind_mps=wind_mps, thrust_factor=thrust_factor)  # (S + 1, N, 6)
    paths = np.transpose(paths, (1, 0, 2))
    p = paths[..., :3]
    chord = x[:-1, None, :3] + s[None, :, None] * (x[1:, None, :3] - x[:-1, None, :3])
    return Flown(t[:-1, None] + s[None, :] * dt[:, None], paths,
                 np.linalg.norm(p[:, -1] - x[1:, :3], axis=1),
                 np.linalg.norm(p - chord, axis=2).max(axis=1))


def between_nodes(record: dict[str, Any], tol: float = GAUGE_TOL,
                  flown: Flown | None = None) -> dict[str, Any]:
    """Smallest gauge of every recorded PV along the integrated path between the nodes.

    Returns:
        ``{"samples_per_interval", "max_node_defect_m", "max_chord_deviation_m",
        "pvs": {name: {"min_gauge", "interval", "t_s", "passed"}}, "passed"}``.
    """
    flown = flown or fly(record)
    pts = flown.path[..., :3].reshape(-1, 3)
    times = flown.t_s.reshape(-1)
    pvs = {}
    for pv in record["prohibited_volumes"]:
        g = pv_gauge(pv, pts, times)
        j = int(np.argmin(g))
        pvs[pv["name"]] = {"min_gauge": float(g[j]),
                           "interval": int(j // (SAMPLES_PER_INTERVAL + 1)),
                           "t_s": float(times[j]), "passed": bool(g[j] >= 1.0 - tol)}
    return {"samples_per_interval": SAMPLES_PER_INTERVAL,
            "max_node_defect_m": float(flown.defect_m.max(initial=0.0)),
            "max_chord_deviation_m": float(flown.deviation_m.max(initial=0.0)),
            "pvs": pvs, "passed": all(v["passed"] for v in pvs.values())}
