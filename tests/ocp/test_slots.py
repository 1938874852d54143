"""Slots: a new active set takes free slots of the compiled model, no rebuild, same answers."""

import numpy as np
import yaml

import avoidopt
from avoidopt.ocp import resolve
from avoidopt.ocp.slots import Slots, park_point, slot_type
from avoidopt.records import build_record
from avoidopt.scenario import validate_scenario
from avoidopt.scenario.generate import city_grid
from avoidopt.verify import certify
from tests.conftest import ROOT

BASE = yaml.safe_load((ROOT / "scenarios" / "hemisphere.yaml").read_text())


def _pvs(*specs):
    return resolve(validate_scenario({**BASE, "prohibited_volumes": list(specs)},
                                     "generated.yaml")).pvs


BOX = {"kind": "box", "size_m": [40.0, 40.0, 60.0]}
BALL = {"kind": "ball", "radius_m": 30.0}


def test_place_keeps_slots_fills_free_ones_of_the_type_and_parks_the_rest():
    a, b, c, d, e = _pvs(*({**BOX, "name": n, "center_m": [100.0 * k, 0.0, 30.0]}
                           for k, n in enumerate("abcd")),
                         {**BALL, "name": "e", "center_m": [0.0, 500.0, 200.0]})
    types = {pv.name: slot_type(pv) for pv in (a, b, c, d, e)}
    assert types["a"] == types["d"] != types["e"]
    slots = Slots.layout((a, b, e), types, np.array([5.0, 6.0, 150.0]), growth=1.5)
    # boxes: 2 needed, 3 slots; the ball: 1 needed, ceil(1.5) = 2 slots
    assert slots.held == ("a", "b", None, "e", None) and slots.parked == 2
    moved = slots.place((b, c, d), types)
    assert moved.held == ("c", "b", "d", None, None)  # b stays; c, d take the free slots
    assert slots.place((a, b, c, d), types) is None  # a fourth box does not fit
    model = moved.model_pvs((b, c, d))
    assert [pv.name for pv in model] == [f"slot{k}" for k in range(5)]
    assert np.array_equal(model[0].center, c.center) and np.array_equal(model[2].center, d.center)
    for parked in model[3:]:  # the parked ball, far behind the aircraft and below ground
        assert parked.kind == "ball"
        assert np.array_equal(parked.center, park_point(np.array([5.0, 6.0, 150.0]), 0.0))
        assert parked.center[0] < -40_000.0 and parked.center[2] < -40_000.0
    assert moved.names({"slot0": 1, "slot1": 2, "slot2": 3, "slot3": 4}) == {
        "c": 1, "b": 2, "d": 3}


def _district_problem(rows_by_reach: bool = False):
    # 100 low buildings about the start (so the active set is in force) and six 90 m
    # towers under the track: at 110 m each is within the clearance (25 m) of the
    # reference while the aircraft is short of it, and leaves the set once it is behind
    filler = city_grid(10, 10, spacing_m=130.0, origin_m=(-1500.0, -2500.0),
                       height_m=(20.0, 30.0), seed=3)
    towers = [{"name": f"tower{k}", "kind": "box", "center_m": [x, 0.0, 45.0],
               "size_m": [40.0, 40.0, 90.0]}
              for k, x in enumerate((700.0, 1000.0, 2300.0, 2600.0, 2900.0, 3400.0))]
    data = {**BASE, "initial_state": {**BASE["initial_state"], "zc_m": 110.0},
            "initial_input": {"mu_deg": 0.0},
            "prohibited_volumes": BASE["prohibited_volumes"] + towers + filler,
            "culling": {"rows_by_reach": rows_by_reach}}
    return avoidopt.compile(validate_scenario(data, "district.yaml"))


def test_a_changing_active_set_is_placed_without_a_rebuild_and_answers_the_same():
    problem = _district_problem()
    assert problem.slots is not None and len(problem.slots.held) == 7
    first = problem.solve(init="reference")
    assert first.status == "optimal"
    nlp, model = problem.nlp, problem.model
    sets, solved = [problem.model_pv_names], [first]
    for k in (5, 10, 25):  # along the plan: the towers passed leave the active set
        solved.append(problem.solve(x0=first.x[k], u0=first.u[k], t0_s=float(first.t_s[k]),
                                    init="reference"))
        sets.append(problem.model_pv_names)
    # back to the start: the towers left behind come back into their parked slots
    back = problem.solve(x0=first.x0, u0=first.u0, t0_s=0.0, init="reference")
    solved.append(back)
    assert len(set(sets)) >= 2 and problem.model_pv_names == sets[0]
    assert problem.nlp is nlp and problem.model is model  # never rebuilt
    assert any(None in sol.slots for sol in solved)  # some solves had parked slots
    # parked slots change nothing: the same PVs in other slots, the same plan
    assert back.status == "optimal" and back.iterations == first.iterations
    assert abs(back.objective - first.objective) <= 1e-9 * abs(first.objective)
    assert np.max(np.abs(back.x - first.x)) < 1e-6
    for sol in solved:
        assert sol.status == "optimal"
        held = {n for n in sol.slots if n is not None}
        # duals by the PVs' names, never a slot's; parked slots are reported nowhere
        assert set(sol.eta) == held and not any(n.startswith("slot") for n in sol.eta)
        record = build_record(sol)
        assert {pv["name"] for pv in record["prohibited_volumes"] if pv["in_model"]} == held
        assert record["culling"]["slots"] == {"count": 7, "parked": 7 - len(held)}
        cert = certify(record)
        assert cert["passed"] and len(cert["clearance"]["pvs"]) == 107


def test_a_point_for_other_pvs_in_the_same_slots_is_not_adopted():
    problem = _district_problem()
    sol = problem.solve()
    key = problem.solve_key
    assert key.startswith(problem.nlp.key + "/")
    other = _district_problem()
    assert other.adopt(sol.ipopt, sol.init, key, sol.x0, sol.u0, 0.0) is not None
    # the same slots holding other PVs: a point for those is not this problem's
    for k in (5, 10):
        far = problem.solve(x0=sol.x[k], u0=sol.u[k], t0_s=float(sol.t_s[k]),
                            init="reference")
    assert far.nlp_key == sol.nlp_key and far.slots != sol.slots
    assert problem.solve_key != key
    assert other.adopt(far.ipopt, far.init, problem.solve_key, sol.x0, sol.u0, 0.0) is None


def test_a_point_for_other_pvs_is_adopted_once_the_slots_hold_them_as_there():
    """Each process's active set has its own history: given the slots' assignment there
    (``held``), this problem holds its own PVs of those names the same way first, and the
    point is then this model's: the same plan, checked against the PVs it left out, and
    certified. A ``held`` naming no PV of the scene, a PV of another slot type, or one PV
    twice is refused, and so is the point."""
    problem = _district_problem()
    sol = problem.solve()
    for k in (5, 10):
        far = problem.solve(x0=sol.x[k], u0=sol.u[k], t0_s=float(sol.t_s[k]),
                            init="reference")
    held, key = problem.slots.held, problem.solve_key
    x0, u0, t0 = sol.x[10], sol.u[10], float(sol.t_s[10])
    other = _district_problem()
    other.solve()
    assert other.slots.held != held
    for forged in (tuple("nosuch" if n is not None and n.startswith("tower") else n
                         for n in held),
                   tuple(reversed(held)),
                   tuple(held[0] if n is not None else None for n in held)):
        assert forged != held
        assert other.adopt(far.ipopt, far.init, key, x0, u0, t0, forged) is None
    assert other.adopt(far.ipopt, far.init, key, x0, u0, t0) is None  # without held
    there = other.adopt(far.ipopt, far.init, key, x0, u0, t0, held)
    assert there is not None and other.slots.held == held and other.solve_key == key
    assert np.array_equal(there.x, far.x)
    left = {pv.name for pv, _ in other.culling.dropped}
    assert not left & {n for n in held if n is not None}
    assert len(left) + len(other.data.pvs) == len(other.scene.pvs)
    assert certify(build_record(there))["passed"]


def test_a_slot_holding_another_pv_starts_from_no_multipliers():
    """``shift-duals`` after the active set changed: the rows and variables of a slot that
    holds another PV than in the solution shifted start at multiplier zero (they were the
    other PV's); every other multiplier is the shifted one."""
    from avoidopt.warmstart import shifted_multipliers, without_slots

    problem = _district_problem()
    sol = problem.solve()
    for k in (5, 10):
        far = problem.solve(x0=sol.x[k], u0=sol.u[k], t0_s=float(sol.t_s[k]),
                            init="reference")
    moved = {f"slot{k}" for k, (a, b) in enumerate(zip(sol.slots, far.slots, strict=True))
             if a != b}
    assert moved and far.nlp_key == sol.nlp_key
    shifted = shifted_multipliers(problem.model, problem.nlp, sol, 3)
    mult_g, zl, zu = without_slots(problem.nlp, shifted, moved)

    def of(items):
        return np.array([any(k in moved for k in (i.index() if isinstance(i.index(), tuple)
                                                  else (i.index(),)))
                         for i in items])

    rows, cols = of(problem.nlp.constraints), of(problem.nlp.variables)
    assert rows.any() and cols.any()
    assert not mult_g[rows].any() and not zl[cols].any() and not zu[cols].any()
    assert np.array_equal(mult_g[~rows], shifted[0][~rows])
    assert np.array_equal(zl[~cols], shifted[1][~cols])
    assert np.array_equal(zu[~cols], shifted[2][~cols])
