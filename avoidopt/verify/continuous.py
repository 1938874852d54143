"""Continuous-time check: the path between nodes, integrated with SciPy at tight tolerance.

The optimiser constrains the nodes only; between them the aircraft flies the equations of
motion under the piecewise-constant inputs. This re-integrates each interval with
``solve_ivp`` from the recorded node state (no optimiser code: only the aircraft model and
the recorded atoms) and reports the smallest gauge along the way, per PV.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from avoidopt.aircraft.backend import numpy_backend
from avoidopt.aircraft.data import load_aircraft
from avoidopt.aircraft.dynamics import f
from avoidopt.verify.certificate import GAUGE_TOL, pv_gauge

SAMPLES_PER_INTERVAL = 40
"""Points per interval at which the integrated path is checked."""


def between_nodes(record: dict[str, Any], tol: float = GAUGE_TOL) -> dict[str, Any]:
    """Smallest gauge of every recorded PV along the integrated path between the nodes.

    Returns:
        ``{"samples_per_interval", "max_node_defect_m", "pvs": {name: {"min_gauge",
        "interval", "t_s", "passed"}}, "passed"}``; the defect is the largest distance
        between an interval's integrated end and the next recorded node.
    """
    ac = load_aircraft(record["scenario"]["aircraft"])
    bk = numpy_backend()
    tr = record["trajectory"]
    t = np.asarray(tr["t"], float)
    x = np.column_stack([tr[k] for k in ("xc", "yc", "zc", "gamma", "chi", "V")])
    u = np.column_stack([tr[k] for k in ("alpha", "mu", "throttle")])
    best = {pv["name"]: (np.inf, -1, 0.0) for pv in record["prohibited_volumes"]}
    defect = 0.0
    s = np.linspace(0.0, 1.0, SAMPLES_PER_INTERVAL + 1)
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        sol = solve_ivp(lambda _, xx, uk=u[k]: f(ac, xx, uk, bk), (0.0, dt), x[k],
                        rtol=1e-10, atol=1e-8, dense_output=True)
        path = sol.sol(s * dt).T
        defect = max(defect, float(np.linalg.norm(path[-1, :3] - x[k + 1, :3])))
        times = t[k] + s * dt
        for pv in record["prohibited_volumes"]:
            g = pv_gauge(pv, path[:, :3], times)
            j = int(np.argmin(g))
            if g[j] < best[pv["name"]][0]:
                best[pv["name"]] = (float(g[j]), k, float(times[j]))
    pvs = {name: {"min_gauge": g, "interval": k, "t_s": ts, "passed": bool(g >= 1.0 - tol)}
           for name, (g, k, ts) in best.items()}
    return {"samples_per_interval": SAMPLES_PER_INTERVAL, "max_node_defect_m": defect,
            "pvs": pvs, "passed": all(v["passed"] for v in pvs.values())}
