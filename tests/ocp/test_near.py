"""Rows near the path (ocp.near): sound bounds, the check after the solve, the same minima."""

import numpy as np
import pytest

import avoidopt
from avoidopt.ocp.near import PairLayout, held_for, pair_bounds, unheld_pairs, widen
from avoidopt.records import build_record
from avoidopt.scenario.loader import load_scenario, scenario_with
from avoidopt.shapes import Box, NormBall
from avoidopt.verify import certify
from avoidopt.verify.clearance import Clearance, Segments
from avoidopt.verify.distance import distances
from avoidopt.verify.regions import from_record
from tests.conftest import ROOT


def _pvs():
    turn = np.array([[np.cos(0.7), -np.sin(0.7), 0], [np.sin(0.7), np.cos(0.7), 0], [0, 0, 1]])
    return [Box(np.array([0.0, 0.0, 50.0]), np.array([30.0, 2.0, 100.0]), turn).canonical("wall"),
            Box(np.array([300.0, 100.0, 80.0]), np.array([120.0, 80.0, 160.0])).canonical("block"),
            NormBall(np.array([-200.0, 50.0, 100.0]), np.full(3, 40.0)).canonical("ball"),
            NormBall(np.array([0.0, -300.0, 60.0]), np.array([90.0, 20.0, 40.0]),
                     rotation=turn).canonical("ellipsoid")]


def test_pair_bounds_never_exceed_the_distance_to_the_node_or_its_chord():
    """Against the verifier's closed forms (its own code) on random low paths: each entry
    at most the distance to its node and to the chord from it, and tight somewhere."""
    rng = np.random.default_rng(5)
    pvs = _pvs()
    regions = [from_record(pv.to_record()) for pv in pvs]
    C = Clearance(regions)
    assert list(C.kind) == ["prism", "prism", "cap", "bound"]  # the last by cvxpy below
    slack = []
    for n in range(40):
        p = np.cumsum(rng.normal(0, 35, (21, 3)), axis=0) + rng.uniform(-300, 300, 3)
        p[:, 2] = np.abs(p[:, 2]) + 10.0
        t = np.arange(21) * 0.4
        for k, pv in enumerate(pvs):
            b = pair_bounds(pv, p, t)
            if C.kind[k] != "bound":
                seg = Segments.path(p, t)
                chord = C.segment_min(np.full(20, k), seg.a, seg.b, seg.t_a, seg.t_b)
                node = C.signed(np.full(21, k), p, t)
            elif n < 3:  # the ellipsoid's distances from its conic program
                rel = p - regions[k].ref
                chord = distances(regions[k], rel[:-1], rel[1:] - rel[:-1]).distance_m
                node = distances(regions[k], rel, np.zeros_like(rel)).distance_m
            else:
                continue
            exact = np.r_[np.minimum(node[:-1], chord), node[-1]]
            assert np.all(b <= np.maximum(exact, 0.0) + 1e-6), pv.name
            slack.append(np.min(np.maximum(exact, 0.0) - b))
    assert min(slack) < 5.0


def test_a_plan_near_a_pair_without_rows_is_found_and_one_far_is_not():
    """Node 7's chord passes 10 m from the block with no rows there: found, with only that
    pair; moved 200 m away, nothing."""
    block = _pvs()[1]
    t = np.arange(11) * 0.5
    p = np.column_stack([np.linspace(150.0, 450.0, 11), np.full(11, 100.0), np.full(11, 80.0)])
    p[:, 1] = 100.0 - 40.0 - 10.0 - 30.0  # 10 m short of the block's south face at its sides
    p[7:9, 1] = 100.0 - 40.0 - 10.0  # node 7 and 8 10 m from it, the chord between them too
    held = {"block": np.zeros(11, bool)}
    held["block"][8] = True
    found = unheld_pairs((block,), held, p, t, clearance_m=23.8)
    assert set(found) == {"block"} and np.flatnonzero(found["block"]).tolist() == [6, 7]
    far = p + [0.0, -200.0, 0.0]
    assert unheld_pairs((block,), held, far, t, clearance_m=23.8) == {}
    assert widen(np.array([0, 0, 0, 1, 0, 0, 0, 0], bool), 2).tolist() == [
        0, 1, 1, 1, 1, 1, 0, 0]


def test_every_row_holding_a_pair_without_rows_is_freed():
    """From the Jacobian's pattern: no kept row has an entry in a fixed variable, and the
    freed rows are the pair's node, chord and polar rows, nothing else."""
    problem = avoidopt.compile(ROOT / "scenarios" / "hemisphere.yaml")
    nlp = problem.nlp
    lay = PairLayout.of(nlp)
    held = {j: np.zeros(problem.data.N + 1, bool) for _, j in lay.variables}
    fixed, free = lay.without(held)
    rows, cols = np.asarray(nlp.jac_rows), np.asarray(nlp.jac_cols)
    kept_rows = np.setdiff1d(np.arange(nlp.m), free)
    assert not np.isin(cols[np.isin(rows, kept_rows)], fixed).any()
    kinds = {nlp.constraints[r].name.split("[")[0] for r in free}
    assert kinds == {"node_exclusion", "segment_exclusion", "node_polar"}
    assert {nlp.variables[v].name.split("[")[0] for v in fixed} == {"y_w"}


@pytest.mark.parametrize("name", ["urban", "city-block"])
def test_rows_near_the_path_keep_the_minimum_and_the_certificate(name):
    """With rows only near the reference (0 m beyond the clearance, the tightest), the
    same minimum to 1e-6 and a certified plan; urban needs a round (its plan comes near a
    pair the reference did not)."""
    base = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    every = avoidopt.compile(base).solve()
    near = avoidopt.compile(scenario_with(base, {"culling.rows_near_m": 0.0}))
    sol = near.solve()
    assert sol.status == every.status == "optimal"
    assert sol.objective == pytest.approx(every.objective, rel=1e-6)
    pairs = sol.culling.pairs
    assert pairs["held"] < 0.2 * pairs["pairs"]
    assert (pairs["rounds"] >= 1) == (name == "urban")
    if name == "urban":  # the least penetration keeps every row (its plan goes into PVs)
        assert held_for(near.soft_twin, {}) is None and held_for(near, {}) is not None
    assert certify(build_record(sol))["passed"]
