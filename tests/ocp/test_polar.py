"""The NLP's own polar constraints, for every atom kind (issue 11, item 6).

For a PV of each kind, points y are sampled in the polar set exactly as the Pyomo model
parameterises it (its coordinates y_w and scales y_t, accepted by the model's own
``node_polar*`` rows and bounds) and checked against an independent support function of
the PV: sup over p in C of y.(p - c) <= 1 (Lemma 2), computed with cvxpy over the
verifier's own set built from the scenario text. Conversely, for points outside C, a
supporting hyperplane found from the exact distance gives a y that the model's rows accept
and that separates the point.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import pytest

import avoidopt
from avoidopt.ocp import build_model, resolve
from avoidopt.ocp.initial import SEPARATING_SCALE, apply_separating_duals
from avoidopt.scenario import load_scenario
from avoidopt.shapes import polar_blocks
from avoidopt.verify.distance import distances
from avoidopt.verify.regions import from_scenario
from tests.ocp.conic import direction, exact_polar, support

KINDS = {
    "2-norm (ellipsoid)": "{name: s, kind: ellipsoid, center_m: [0, 0, 400], "
                          "semi_axes_m: [200, 120, 90], yaw_deg: 30, pitch_deg: 15}",
    "1-norm": "{name: s, kind: ball, center_m: [0, 0, 400], radii_m: [200, 150, 100], p: 1, "
              "roll_deg: 20}",
    "inf-norm (box)": "{name: s, kind: box, center_m: [0, 0, 400], size_m: [300, 200, 150], "
                      "yaw_deg: 40}",
    "p-norm": "{name: s, kind: ball, center_m: [0, 0, 400], radii_m: [200, 150, 100], p: 3.5}",
    "halfspace block": "{name: s, kind: polytope, vertices_m: [[-100, -80, 300], [150, -60, 320],"
                       " [20, 140, 310], [0, 0, 520], [-60, 40, 280]]}",
    "finite cylinder (2-norm and inf-norm)": "{name: s, kind: cylinder, center_xy_m: [0, 0], "
                                             "radius_m: 120, base_z_m: 300, height_m: 200}",
    "prism (halfspace)": "{name: s, kind: prism, footprint_xy_m: [[-100, -50], [120, -80], "
                         "[90, 100], [-80, 60]], base_z_m: 250, height_m: 300}",
    "capsule (split axis, weighted terms)": "{name: s, kind: capsule, start_m: [-150, 40, 250], "
                                            "end_m: [120, -60, 480], radius_m: 70}",
}


def one_pv_case(folder, spec: str):
    """A two-interval model of the one PV ``spec`` (scenario YAML text), and its pieces.

    Returns ``(model, verifier region, polar blocks, G, polar centre, atom scales per
    node, canonical PV)``.
    """
    path = folder / "s.yaml"
    path.write_text("initial_state: {xc_m: -3000, zc_m: 400, V_mps: 130}\n"
                    "horizon: {N: 2, tf_s: 2}\nprohibited_volumes:\n  - " + spec + "\n")
    sc = avoidopt.load_scenario(path)
    m = build_model(resolve(sc))
    m.source_path = str(path)
    region = from_scenario(str(path))[0][0]
    blocks, G = polar_blocks(sc.pvs[0])
    c = np.array([pyo.value(m.pv_center["s", d]) for d in m.D])  # the polar set's centre
    n_t = len(list(m.y_t.keys())) // len(m.I)  # atom scales per node (0: a single atom)
    return m, region, blocks, G, c, n_t, sc.pvs[0]


@pytest.fixture(scope="module", params=list(KINDS))
def case(request, tmp_path_factory):
    return one_pv_case(tmp_path_factory.mktemp("polar"), KINDS[request.param])[:6]


def _rows(m, j="s"):
    """The model's polar rows of PV ``j`` at node 0."""
    rows = []
    for comp in (m.node_polar, m.node_polar_box, m.node_polar_total):
        rows += [c for idx, c in comp.items() if idx[0] == 0 and idx[1] == j]
    return rows


def _accepted(m, tol=1e-9) -> bool:
    for c in _rows(m):
        body = pyo.value(c.body)
        if (c.lower is not None and body < pyo.value(c.lower) - tol) or \
                (c.upper is not None and body > pyo.value(c.upper) + tol):
            return False
    for v in list(m.y_w.values()) + list(m.y_t.values()):
        if (v.lb is not None and v.value < v.lb - tol) or \
                (v.ub is not None and v.value > v.ub + tol):
            return False
    return True


def _set(m, w: np.ndarray, t: np.ndarray) -> None:
    ws = [v for (i, j, a), v in m.y_w.items() if i == 0]
    for v, val in zip(ws, w, strict=True):
        v.set_value(float(val), skip_validation=True)
    ts = [v for (i, j, k), v in m.y_t.items() if i == 0]
    for v, val in zip(ts, t, strict=True):
        v.set_value(float(val), skip_validation=True)


def test_sampled_polar_points_satisfy_lemma_2(case):
    m, region, blocks, G, c, n_t = case
    rng = np.random.default_rng(11)
    best = 0.0
    for _ in range(25):
        w = rng.normal(size=G.shape[1])
        for b in blocks:
            sl = slice(b.start, b.start + b.size)
            w[sl] = np.where(b.lower() >= 0, np.abs(w[sl]), w[sl])
        t = rng.dirichlet(np.ones(n_t)) if n_t else np.zeros(0)
        lo, hi = 0.0, 1e3  # the largest scale of w the model's rows accept: the boundary
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            _set(m, mid * w, t)
            lo, hi = (mid, hi) if _accepted(m) else (lo, mid)
        _set(m, lo * w, t)
        assert _accepted(m) and lo > 0
        y = np.array([pyo.value(m.y[0, "s", d]) for d in m.D])
        h = support(region, y, c)
        assert h <= 1.0 + 1e-6
        best = max(best, h)
    # the lifted coordinates map boundary points inside C° too (w+ and w- cancelling, atom
    # scales summing below one), but the samples must reach near its boundary
    assert best >= 0.5

def test_points_outside_are_separated_by_a_polar_point(case):
    m, region, blocks, G, c, n_t = case
    rng = np.random.default_rng(5)
    tested = 0
    for p in c + rng.normal(scale=300.0, size=(40, 3)):
        dist = distances(region, region.offsets(p[None], 0.0), np.zeros((1, 3)))
        if dist.distance_m[0] < 1.0:
            continue
        # the supporting hyperplane at the closest point q: n.(x - q) <= 0 on C
        q = p - dist.distance_m[0] * direction(region, p)
        n = p - q
        # (shrunk by 1e-3: the closest point is known to the conic solver's accuracy only)
        y = n / float(n @ (q - c)) / (1 + 1e-3)
        # a witness in the model's coordinates (cvxpy); the model's rows are the judge
        w, t = exact_polar(G, blocks, n_t, y)
        _set(m, w, t[:n_t])
        assert _accepted(m, tol=1e-7), p
        y_model = np.array([pyo.value(m.y[0, "s", d]) for d in m.D])
        assert np.allclose(y_model, y, atol=1e-9 + 1e-6 * np.abs(y).max())
        assert float(y_model @ (p - c)) > 1.0
        tested += 1
    assert tested >= 10


def test_separating_duals_are_polar_points_that_separate(case):
    """The ``separating`` guess: y_i in the polar set (the model's rows accept it) with
    y_i.(q_i - c) = SEPARATING_SCALE * gauge(q_i), q_i the chord's midpoint, and an
    independent support function of the PV of at most 1 (Lemma 2)."""
    m, region, blocks, G, c, n_t = case
    data = resolve(load_scenario(m.source_path))
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = c + rng.normal(scale=400.0, size=(len(m.I), 3))
        for i in m.I:
            for n, s in enumerate(("xc", "yc", "zc")):
                m.x[i, s].set_value(float(p[i, n]), skip_validation=True)
        apply_separating_duals(m, data)
        assert _accepted(m)
        pv = data.pvs[0]
        mid = 0.5 * (p[0] + p[1]) if data.between_nodes else p[0]
        y = np.array([pyo.value(m.y[0, "s", d]) for d in m.D])
        assert float(y @ (mid - c)) == pytest.approx(SEPARATING_SCALE * float(pv.gauge(mid)),
                                                     rel=1e-9)
        assert support(region, y, c) <= SEPARATING_SCALE + 1e-6


def test_a_declared_row_is_the_blocks_scale_shrunk_by_at_most_its_rounding():
    """A block with no row of its own gets one from its declaration (the capsule's)."""
    from avoidopt.ocp.polar import POLAR_ROWS, ROW_ROUNDING, _declared_row
    from avoidopt.shapes import CapsulePolar, OneNormPolar

    assert CapsulePolar not in POLAR_ROWS
    block = CapsulePolar(0, 0, 4, 3.5)
    rng = np.random.default_rng(2)
    for _ in range(500):
        w = rng.normal(size=4)
        w[:2] = np.abs(w[:2])
        w /= block.scale(w)  # on the polar set's boundary
        assert not _declared_row(list(w), 1.0, block)  # the boundary itself: just outside
        assert _declared_row(list((1.0 - 1.01 * ROW_ROUNDING) * w), 1.0, block)
        assert not _declared_row(list(1.001 * w), 1.0, block)
    with pytest.raises(ValueError, match="no smooth row for its inf-norm term"):
        _declared_row([0.0, 0.0, 0.0], 1.0, OneNormPolar(0, 0, 3))
