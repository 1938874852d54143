"""The clearance is a distance: the exclusion rows against exact distances (issue 32).

For a PV of every atom kind, the model's own ``node_exclusion`` and ``terminal_ray_offset``
rows are evaluated at points ``p`` and polar points ``y`` (accepted by the model's own polar
rows). The largest clearance a row accepts is found by bisection on ``m.clearance_m``, and
compared with the exact distance from ``p`` to the PV (the verifier's cvxpy program over the
set built from the scenario text): never more (soundness), and, for the ``y`` of the
supporting plane at the closest point, equal to it (exactness), whatever the PV's aspect
ratio.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import pytest

import avoidopt
from avoidopt.verify.distance import distances
from avoidopt.verify.regions import from_scenario
from tests.ocp.conic import direction, nearest_polar, support
from tests.ocp.test_polar import _accepted, one_pv_case

KINDS = {
    "ball (round: gauge form)": "{name: s, kind: ball, center_m: [0, 0, 400], radius_m: 150}",
    "infinite cylinder (round: gauge form)": "{name: s, kind: cylinder, center_xy_m: [0, 0], "
                                             "radius_m: 120}",
    "ellipsoid": "{name: s, kind: ellipsoid, center_m: [0, 0, 400], semi_axes_m: [200, 120, 9],"
                 " yaw_deg: 30, pitch_deg: 15}",
    "1-norm": "{name: s, kind: ball, center_m: [0, 0, 400], radii_m: [200, 150, 10], p: 1, "
              "roll_deg: 20}",
    "thin box (a 2 m wall)": "{name: s, kind: box, center_m: [0, 0, 400], size_m: [2, 400, 60],"
                             " yaw_deg: 40}",
    "p-norm": "{name: s, kind: ball, center_m: [0, 0, 400], radii_m: [200, 150, 15], p: 3.5}",
    "sliver polytope": "{name: s, kind: polytope, vertices_m: [[-100, -80, 300], [150, -60, 300],"
                       " [20, 140, 300], [0, 0, 303], [-60, 40, 301]]}",
    "finite cylinder (two atoms)": "{name: s, kind: cylinder, center_xy_m: [0, 0], "
                                   "radius_m: 120, base_z_m: 300, height_m: 4}",
    "prism": "{name: s, kind: prism, footprint_xy_m: [[-100, -50], [120, -80], [121, -78], "
             "[-80, 60]], base_z_m: 250, height_m: 300}",
    "capsule (a thin guy wire)": "{name: s, kind: capsule, start_m: [-300, 200, 500], "
                                 "end_m: [300, -200, 250], radius_m: 3}",
}


@pytest.fixture(scope="module", params=list(KINDS))
def case(request, tmp_path_factory):
    return one_pv_case(tmp_path_factory.mktemp("exclusion"), KINDS[request.param])


def _witness(G, blocks, n_t, y):
    """Polar coordinates (w, t) in the model's parameterisation with G w nearest ``y``."""
    w, t = nearest_polar(G, blocks, n_t, y)
    for b in blocks:  # the solver's last digits: back onto the coordinates' lower bounds
        w[b.start:b.start + b.size] = np.maximum(w[b.start:b.start + b.size], b.lower())
    if not n_t:
        return w, np.zeros(0)
    # each atom's scale: its block's; then the scales' total onto <= 1
    t = np.array([b.scale(w[b.start:b.start + b.size]) for b in blocks])
    total = max(1.0, float(t.sum()))
    return w / total, t / total


def _place_accepted(m, p, w, t):
    """:func:`_place`, pulled into the polar set by the least factor the model's rows accept.

    (The conic solver's last digits may leave the witness just outside.)
    """
    for shrink in (0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5):
        _place(m, p, w / (1 + shrink) ** 2, t / (1 + shrink))
        if _accepted(m, tol=0.0):
            return
    raise AssertionError("no witness the model's polar rows accept")


def _place(m, p, w, t):
    """Node 0 and the terminal node at ``p``, their duals (y_0, eta) at ``w``, ``t``."""
    N = m.I.last()
    for i in (0, N):
        for n, s in enumerate(("xc", "yc", "zc")):
            m.x[i, s].set_value(float(p[n]), skip_validation=True)
    for (i, _j, a), v in m.y_w.items():
        if i == 0:
            v.set_value(float(w[a]), skip_validation=True)
    for (_j, a), v in m.eta_w.items():
        v.set_value(float(w[a]), skip_validation=True)
    for (i, _j, k), v in m.y_t.items():
        if i == 0:
            v.set_value(float(t[k]), skip_validation=True)
    for (_j, k), v in m.eta_t.items():
        v.set_value(float(t[k]), skip_validation=True)


def _accepted_clearance(m, row, tol_m: float = 1e-7) -> float:
    """The largest ``m.clearance_m`` (m, to ``tol_m``) the row accepts at the current point."""
    def ok(cl):
        m.clearance_m.set_value(cl)
        return pyo.value(row.body) >= pyo.value(row.lower) - 1e-12
    if not ok(0.0):
        return -np.inf
    lo, hi = 0.0, 1e5
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _points(c, rng, n=30):
    return c + rng.normal(scale=250.0, size=(n, 3))


def test_the_supporting_plane_asks_exactly_the_distance(case):
    """At the best y the row accepts the exact distance, for thin and round PVs alike."""
    m, region, blocks, G, c, n_t, pv = case
    rng = np.random.default_rng(32)
    tested = 0
    for p in _points(c, rng):
        dist = float(distances(region, region.offsets(p[None], 0.0),
                               np.zeros((1, 3))).distance_m[0])
        if dist < 1.0:
            continue
        q = p - dist * direction(region, p)
        nrm = p - q
        # the best polar point (the supporting plane at q), or the model's nearest to it:
        # the closest point is known to the conic solver's accuracy only
        _place_accepted(m, p, *_witness(G, blocks, n_t, nrm / float(nrm @ (q - c))))
        for row in (m.node_exclusion[0, "s"], m.terminal_ray_offset["s"]):
            accepted = _accepted_clearance(m, row)
            # never more than the distance; at most 1e-4 of it (and the shrink) less
            assert accepted <= dist + 1e-3
            assert accepted >= dist * (1 - 1e-3) - 1e-2
        tested += 1
    assert tested >= 10


def test_no_polar_point_asks_less_than_the_distance(case):
    """Soundness: whatever y the polar rows accept, the row's clearance <= exact distance."""
    m, region, blocks, G, c, n_t, pv = case
    rng = np.random.default_rng(7)
    for p in _points(c, rng, 12):
        dist = float(distances(region, region.offsets(p[None], 0.0),
                               np.zeros((1, 3))).distance_m[0])
        for _ in range(6):
            # a polar point: a random y in G's range scaled onto the polar set (support 1)
            y = G @ np.abs(rng.normal(size=G.shape[1]))
            h = support(region, y, c) * (1 + 1e-6)  # just inside the polar set
            _place_accepted(m, p, *_witness(G, blocks, n_t, y / h))
            accepted = _accepted_clearance(m, m.node_exclusion[0, "s"])
            if np.isfinite(accepted):
                assert accepted <= max(dist, 0.0) + 1e-3


def test_round_pvs_keep_the_gauge_form_and_others_the_distance_form(case):
    m, region, blocks, G, c, n_t, pv = case
    assert ("s" in m.J_round) == pv.gauge_is_distance
    assert pv.gauge_is_distance == (pv.kind in ("ball", "cylinder") and len(pv.atoms) == 1
                                    and pv.atoms[0].norm == "2")


WALL = """aircraft: b767-300
initial_state: {{xc_m: 0, yc_m: 0, zc_m: {z0}, gamma_deg: 0, chi_deg: 0, V_mps: 130}}
initial_input: {{mu_deg: 0}}
prohibited_volumes:
  - {{name: wall, kind: box, center_m: [1500, 0, 30], size_m: [{thickness}, 400, 60]}}
"""


def _wall(tmp_path, thickness, z0):
    path = tmp_path / f"wall-{thickness}-{z0}.yaml"
    path.write_text(WALL.format(thickness=thickness, z0=z0))
    problem = avoidopt.compile(path)
    return problem, problem.solve(), from_scenario(str(path))[0][0]


@pytest.mark.parametrize("thickness", [2, 20, 60])
def test_a_wall_50_m_below_is_flown_over_straight(tmp_path, thickness):
    """Level 50 m above a wall's roof: more than the clearance, so no climb, however thin."""
    problem, sol, _ = _wall(tmp_path, thickness, 110)
    assert problem.tightening.clearance_m < 50.0
    assert sol.status == "optimal" and sol.safety.safe
    assert sol.x[:, 2].max() - 110.0 <= 2.0


def test_a_thin_wall_10_m_below_is_cleared_by_the_clearance_asked(tmp_path):
    """10 m above a 2 m wall the plan must climb, and keeps the clearance, not 30x it."""
    problem, sol, region = _wall(tmp_path, 2, 70)
    assert sol.status == "optimal" and sol.safety.safe
    p = sol.x[:, :3]
    chords = distances(region, region.offsets(p[:-1], 0.0), p[1:] - p[:-1]).distance_m
    clearance = problem.tightening.clearance_m
    assert clearance - 1e-3 <= chords.min() <= 1.02 * clearance
