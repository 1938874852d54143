"""The verifier's integration of its own equations of motion."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from avoidopt.verify.continuous import INPUTS, SAMPLES_PER_INTERVAL, STATES, aircraft_of
from avoidopt.verify.eom import PointMass


def test_flow_follows_the_equations_to_a_nanometre(solved):
    """Every interval of the hemisphere plan, as the certificate integrates it, against
    SciPy's DOP853 at rtol 1e-13 on the same rates (100 ms RK4 steps: 2e-9 m; 5 ms: 4e-12 m)."""
    _, _, rec = solved("hemisphere")
    model = PointMass(aircraft_of(rec))
    tr = rec["trajectory"]
    t = np.asarray(tr["t"], float)
    x = np.column_stack([tr[k] for k in STATES])
    u = np.column_stack([tr[k] for k in INPUTS])
    dt = np.diff(t)
    paths = model.flow(x[:-1], u[:-1], dt[:, None], SAMPLES_PER_INTERVAL)  # (S + 1, N, 6)
    s = np.linspace(0.0, 1.0, SAMPLES_PER_INTERVAL + 1)
    worst = 0.0
    for k in range(len(dt)):
        exact = solve_ivp(lambda _t, xx, k=k: model.rates(xx, u[k]), (0.0, dt[k]), x[k],
                          method="DOP853", t_eval=s * dt[k], rtol=1e-13, atol=1e-10)
        worst = max(worst, float(np.abs(paths[:, k, :3] - exact.y[:3].T).max()))
    assert worst < 1e-9
