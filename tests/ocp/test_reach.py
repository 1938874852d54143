"""Rows only where they can bind: a PV's rows start at the first node that can come near it."""

import numpy as np
import pytest

from avoidopt.ocp.culling import REACH_FACTOR
from avoidopt.ocp.reach import LOOKAHEAD_NODES, PAD_M, TIER_NODES, first_rows, reach_holds, tier
from avoidopt.ocp.slots import Slots, slot_type
from avoidopt.records import build_record
from avoidopt.verify import certify
from tests.ocp.test_slots import BOX, _district_problem, _pvs


def test_first_row_is_the_first_node_whose_reach_comes_within_the_clearance():
    (far,) = _pvs({**BOX, "name": "far", "center_m": [2000.0, 0.0, 30.0]})
    p0, V, dt, N, m = np.array([0.0, 0.0, 30.0]), 150.0, 0.4, 50, 25.0
    f = first_rows((far,), p0, V, dt, N, m)["far"]
    d = float(far.distance_lower_bound_m(p0))  # 1980 m to the box's face
    reach = REACH_FACTOR * V * dt * np.minimum(np.arange(1, N + 2), N)
    assert d - reach[f] <= m + PAD_M < d - reach[f - 1]
    assert 0 < f < N
    # a PV moving toward the aircraft is reached sooner; one beside the start at once
    (moving,) = _pvs({**BOX, "name": "far", "center_m": [2000.0, 0.0, 30.0],
                      "velocity_mps": [-50.0, 0.0, 0.0]})
    assert first_rows((moving,), p0, V, dt, N, m)["far"] < f
    (near,) = _pvs({**BOX, "name": "near", "center_m": [60.0, 0.0, 30.0]})
    assert first_rows((near,), p0, V, dt, N, m)["near"] == 0
    # beyond the horizon's reach: rows at the last node only (its dual and the ray's)
    (gone,) = _pvs({**BOX, "name": "gone", "center_m": [9000.0, 0.0, 30.0]})
    assert first_rows((gone,), p0, V, dt, N, m)["gone"] == N


def test_slots_hold_a_pv_only_from_its_first_row_and_spares_sit_a_tier_earlier():
    a, b, c = _pvs(*({**BOX, "name": n, "center_m": [100.0 * k, 0.0, 30.0]}
                     for k, n in enumerate("abc")))
    types = {pv.name: slot_type(pv) for pv in (a, b, c)}
    need = {"a": 12 + LOOKAHEAD_NODES, "b": 27 + LOOKAHEAD_NODES, "c": 3}
    slots = Slots.layout((a, b), types, np.zeros(3), growth=2.0, need=need)
    assert slots.held == ("a", "b", None, None)
    assert slots.firsts == (10, 25, 10 - TIER_NODES, 25 - TIER_NODES)
    assert tier(12) == 10 and tier(27) == 25
    assert slots.fit(need) and not slots.fit({**need, "a": 9})
    # a closing in below its slot's first row moves to the spare before it; c needs
    # node 3 and no free slot starts that early
    moved = slots.place((a, b), types, {**need, "a": 7})
    assert moved.held == (None, "b", "a", None)
    assert slots.place((a, b, c), types, need) is None
    assert slots.place((a, b, c), types, {**need, "c": 22}).held == ("a", "b", None, "c")


def test_a_district_plan_with_rows_by_reach_keeps_the_clearance_at_every_node_left_out():
    """The district of the slot tests: its model leaves each tower's early nodes out; the
    plan keeps the clearance there anyway (measured, not assumed), stays within the reach,
    and the certificate passes on every PV."""
    problem = _district_problem(rows_by_reach=True)
    sol = problem.solve()
    assert sol.status == "optimal"
    firsts = dict(zip((pv.name for pv in problem.model_data.pvs), problem.slots.firsts,
                      strict=True))
    held = {n: firsts[f"slot{k}"] for k, n in enumerate(problem.slots.held) if n is not None}
    assert any(f > 0 for f in held.values())  # rows were left out
    m = problem.model
    y_nodes = {(i, j) for i, j, _ in m.y_w}
    for k, n in enumerate(problem.slots.held):
        f = problem.slots.first(k)
        assert {i for i, j in y_nodes if j == f"slot{k}"} == set(range(f, len(sol.x)))
        if n is None or f == 0:
            continue
        pv = next(p for p in problem.data.pvs if p.name == n)
        clear = pv.distance_lower_bound_m(sol.x[: f + 1, :3])
        assert clear.min() >= problem.tightening.clearance_m, n
    assert reach_holds(sol.x, sol.x0[:3], problem.envelope.speed_max_mps, problem.scene.dt_s)
    assert certify(build_record(sol))["passed"]


def test_a_plan_beyond_the_reach_rebuilds_the_model_with_every_row():
    problem = _district_problem(rows_by_reach=True)
    sol = problem.solve()
    assert any(problem.slots.firsts)
    wild = sol.x.copy()
    wild[1, 0] += 5000.0  # a node no aircraft reaches in one interval
    assert not problem._reach_held(wild)
    assert not any(problem.slots.firsts) and problem.changes["rebuilds"] == 2
    assert problem.solve().status == "optimal"


def test_closing_in_moves_a_pv_to_earlier_rows_and_every_plan_is_certified():
    """Along the plan the towers ahead come closer: each PV the model holds is always in a
    slot whose rows start at or before its own first row (moved, or the model rebuilt),
    and every plan is certified against every PV of the scene."""
    problem = _district_problem(rows_by_reach=True)
    first = problem.solve()
    for k in (5, 10, 25):
        sol = problem.solve(x0=first.x[k], u0=first.u[k], t0_s=float(first.t_s[k]))
        assert sol.status == "optimal"
        assert problem.slots.fit(problem._need(problem.data.pvs))
        assert certify(build_record(sol))["passed"]


@pytest.fixture
def no_lookahead(monkeypatch):
    """Slots start at their PV's own first row: a PV closing in rebuilds at once."""
    import avoidopt.ocp.slots

    monkeypatch.setattr(avoidopt.ocp.slots, "LOOKAHEAD_NODES", 0)


def test_a_shift_survives_the_rebuild_of_a_pv_closing_in(no_lookahead):
    """A tower closing in past its slot's first row rebuilds the model; the plan in hand,
    shifted, still starts the next solve (by variable name), not the reference."""
    from avoidopt.guess import Shift

    problem = _district_problem(rows_by_reach=True)
    first = problem.solve()
    k = 10
    shifted = problem.solve(x0=first.x[k], u0=first.u[k], t0_s=float(first.t_s[k]),
                            init=Shift(first, float(first.t_s[k])))
    assert shifted.nlp_key != first.nlp_key  # rebuilt: other first rows
    assert shifted.init == f"shift:{k}" and shifted.status == "optimal"
    assert certify(build_record(shifted))["passed"]


def test_a_model_the_user_extended_never_solves_with_rows_a_pv_closing_in_needs(no_lookahead):
    """Found by a review: a rebuild the user's extension refuses must not leave the rows
    out for good. A plan beyond the reach raises, and so does a solve from closer in (its
    tower needs rows the model lacks); neither is an unsafe plan called optimal."""
    import pyomo.environ as pyo
    import pytest

    from avoidopt.errors import ModelChangedError
    from avoidopt.scenario import validate_scenario
    from tests.ocp.test_slots import BASE

    tower = {"name": "tower", "kind": "box", "center_m": [1500.0, 0.0, 200.0],
             "size_m": [40.0, 40.0, 400.0]}
    data = {**BASE, "initial_input": {"mu_deg": 0.0}, "prohibited_volumes": [tower],
            "culling": {"rows_by_reach": True, "active_above": 0}}
    import avoidopt

    problem = avoidopt.compile(validate_scenario(data, "tower.yaml"))
    assert problem.slots.firsts[0] > 0
    problem.model.extra = pyo.Constraint(expr=problem.model.x[50, "zc"] >= -1e5)
    problem.sync()
    wild = problem.x_ref.copy()
    wild[1, 0] += 5000.0
    with pytest.raises(ModelChangedError):
        problem._reach_held(wild)
    assert problem._rows_by_reach and problem.slots.firsts[0] > 0
    closer = problem.x0.copy()
    closer[0] = 900.0
    with pytest.raises(ModelChangedError, match="closer than its slot's first row"):
        problem.solve(x0=closer, u0=problem.u0, t0_s=900.0 / 130.0)
