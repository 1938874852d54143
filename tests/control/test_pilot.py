"""Pilot models and the pieces of the loop that need no solver."""

from pathlib import Path

import numpy as np
import pytest

from avoidopt.control import ConstantPilot, PursuitPilot, SchedulePilot, make_pilot
from avoidopt.ocp import resolve
from avoidopt.scenario import load_scenario
from avoidopt.scenario.simulation import ConstantPilotSpec, PursuitPilotSpec, SchedulePilotSpec


@pytest.fixture(scope="module")
def hostile():
    return load_scenario("hostile-pilot")


def test_constant_pilot_holds_the_trimmed_input(hostile):
    data = resolve(hostile)
    pilot = make_pilot(ConstantPilotSpec(), data, data.pvs)
    assert isinstance(pilot, ConstantPilot)
    assert np.array_equal(pilot.command(30.0, data.x0, data.u0 * 0), data.u0)


def test_schedule_pilot_switches_at_its_times(hostile):
    data = resolve(hostile)
    spec = SchedulePilotSpec(kind="schedule", inputs=[{"t_s": 0.0, "mu_deg": 0.0},
                                                      {"t_s": 5.0, "mu_deg": 15.0,
                                                       "throttle": 0.9}])
    pilot = SchedulePilot(spec, data)
    early, late = pilot.command(4.9, data.x0, data.u0), pilot.command(5.0, data.x0, data.u0)
    assert early[1] == pytest.approx(0.0) and late[1] == pytest.approx(np.radians(15.0))
    assert late[2] == 0.9
    # alpha not given: trimmed, so a banked level turn needs more of it than wings level
    assert late[0] > early[0]


def test_schedule_must_be_in_time_order():
    with pytest.raises(ValueError, match="increasing"):
        SchedulePilotSpec(kind="schedule", inputs=[{"t_s": 5.0}, {"t_s": 1.0}])


@pytest.mark.parametrize(("y_target", "sign"), [(2000.0, 1.0), (-2000.0, -1.0)])
def test_pursuit_banks_towards_the_target(hostile, y_target, sign):
    data = resolve(hostile)
    target = data.pvs[0]
    pilot = PursuitPilot(PursuitPilotSpec(kind="pursuit", target=target.name), data, target)
    x = data.x0.copy()
    x[:2] = target.center[:2] - [3000.0, y_target]  # target ahead and to one side
    x[4] = 0.0
    u = pilot.command(0.0, x, data.u0)
    assert np.sign(u[1]) == sign
    assert abs(u[1]) <= data.u_ub[1] + 1e-12


def test_unknown_pursuit_target_is_an_input_error(hostile, tmp_path):
    import yaml

    from avoidopt.errors import ScenarioError

    text = tmp_path / "s.yaml"
    data = yaml.safe_load(Path(hostile.source).read_text())
    data["simulation"]["pilot"]["target"] = "nowhere"
    data["simulation"]["delay_s"] = 5.0
    text.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(text)
    msgs = [str(p) for p in exc.value.problems]
    assert any("simulation.pilot.target" in m and "nowhere" in m for m in msgs)
    assert any("simulation" in m and "delay_s must not exceed cycle_s" in m for m in msgs)
