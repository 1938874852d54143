"""Parked slots out of every plan's way (issue 46, item 3).

A slot no PV holds keeps a copy of a PV of its type somewhere no plan can come near. For
an infinite cylinder "below the ground" is the column the aircraft flies in: the start
inside a phantom, and "no safe plan" where there is one. Parked PVs now stand behind the
aircraft, and the reach at each state and each plan are checked to keep clear of them.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import avoidopt
from avoidopt.ocp import resolve
from avoidopt.ocp import slots as slots_mod
from avoidopt.ocp.slots import PARK_CLEAR_M, Slots, slot_type
from avoidopt.scenario import validate_scenario
from tests.conftest import ROOT

TRAP = yaml.safe_load((ROOT / "scenarios" / "four-cylinders-trap.yaml").read_text())


def _trap(tmp_path):
    """The trap with the active set in force from one PV on: slots, and free ones."""
    path = tmp_path / "trap.yaml"
    path.write_text(yaml.safe_dump({**TRAP, "culling": {"active_above": 1, "corridor_m": 0},
                                    "horizon": {"N": 10, "tf_s": 20.0}}))  # short: fast
    return path


def test_a_free_slot_of_infinite_cylinders_is_no_column_over_the_start():
    pvs = resolve(validate_scenario(TRAP, "trap.yaml")).pvs
    types = {pv.name: slot_type(pv) for pv in pvs}
    assert len(set(types.values())) == 1 and all(np.isinf(pv.radius_m) for pv in pvs)
    p0 = np.array([0.0, 0.0, 300.0])
    slots = Slots.layout(pvs[:2], types, p0, growth=2.0)
    parked = [pv for pv, n in zip(slots.model_pvs(pvs[:2]), slots.held, strict=True)
              if n is None]
    assert len(parked) == 2
    reach = 3000.0
    for pv in parked:  # the whole reach keeps far from it: 50 km behind
        assert (pv.gauge(p0) - 1.0) / pv.lipschitz > reach + PARK_CLEAR_M
    assert slots.park_clear(p0, reach, 23.8)


def _parked_gauge_at_start(problem) -> float:
    return min(float(pv.gauge(problem.x0[:3])) for pv in problem.slots.parked_pvs())


def _park_at(problem, where: np.ndarray) -> None:
    """Put the model's free slots at ``where`` (m), as the old code parked them."""
    from dataclasses import replace

    from avoidopt import ocp

    problem.slots = replace(problem.slots, park_m=np.asarray(where, float))
    for pv in problem.slots.parked_pvs():
        ocp.set_pv(problem.model, pv)
    problem._slot_pvs = problem.slots.model_pvs(problem.data.pvs)


def test_slots_parked_inside_the_reach_are_parked_again_at_the_next_state(tmp_path):
    """Parked under the start (the old place): the next state parks them behind."""
    problem = avoidopt.compile(_trap(tmp_path))
    problem._build(problem.data.pvs, growth=3.0)  # room: free slots of the cylinders' type
    assert problem.slots.parked >= 2 and _parked_gauge_at_start(problem) > 100.0
    _park_at(problem, [0.0, 0.0, -50_000.0])
    assert _parked_gauge_at_start(problem) < 1.0  # the column the aircraft flies in
    problem.set_state(x0=problem.x0)
    assert _parked_gauge_at_start(problem) > 100.0
    sol = problem.solve()
    assert sol.status == "optimal" and sol.safety.safe


def test_a_plan_whose_terminal_ray_meets_a_parked_slot_is_solved_again(tmp_path, monkeypatch):
    """Parked 5 km ahead, beyond the reach but on the terminal ray: parked again, solved."""
    problem = avoidopt.compile(_trap(tmp_path))
    monkeypatch.setattr(slots_mod, "park_point", lambda p0, heading: np.array(
        [float(p0[0]) + problem.reach_m + 2_000.0, float(p0[1]), 0.0]))
    problem._build(problem.data.pvs, growth=3.0)
    assert problem.slots.park_clear(problem.x0[:3], problem.reach_m, 23.8)  # reach: clear
    monkeypatch.undo()
    before = problem.slots.park_m.copy()
    sol = problem.solve()
    assert sol.status == "optimal" and sol.safety.safe
    assert not np.array_equal(problem.slots.park_m, before)  # parked again, behind
    assert problem.slots.park_m[0] < -40_000.0


@pytest.mark.parametrize("growth", [3.0])
def test_with_no_place_to_park_the_model_has_no_free_slot(tmp_path, monkeypatch, growth):
    """A park point the reach is never clear of: the model is built with no free slot."""
    problem = avoidopt.compile(_trap(tmp_path))
    monkeypatch.setattr(slots_mod, "park_point", lambda p0, heading: np.asarray(p0, float))
    problem._build(problem.data.pvs, growth=growth)
    assert problem.slots.parked == 0
    problem.set_state(x0=problem.x0)
    assert problem.slots.parked == 0
