"""The active set: a district flown over stays out of the model; a PV the plan nears joins it."""

import numpy as np
import yaml

import avoidopt
from avoidopt.ocp.culling import CORRIDOR_REASON
from avoidopt.records import build_record
from avoidopt.scenario import validate_scenario
from avoidopt.scenario.generate import city_grid
from avoidopt.verify import certify
from tests.conftest import ROOT

BASE = yaml.safe_load((ROOT / "scenarios" / "hemisphere.yaml").read_text())


def _scene(extra, **changes):
    data = {**BASE, **changes, "prohibited_volumes": BASE["prohibited_volumes"] + extra}
    return validate_scenario(data, "generated.yaml")


def test_a_district_flown_over_stays_out_of_the_model_and_is_certified():
    # 100 buildings of 40-80 m under the path at 150 m, short of the dome
    district = city_grid(10, 10, spacing_m=130.0, origin_m=(0.0, -700.0),
                         height_m=(40.0, 80.0))
    # every row for the dome's slot (the default): the model is then the hemisphere's own
    problem = avoidopt.compile(_scene(district))
    assert problem.model_pv_names == {"dome"}
    alone = avoidopt.compile("hemisphere").solve()
    sol = problem.solve()
    assert sol.status == "optimal" and sol.culling.rounds == ()
    assert sol.iterations == alone.iterations
    assert abs(sol.objective - alone.objective) <= 1e-9 * abs(alone.objective)
    # rows by reach leave out the dome's first nodes, which cannot bind: the same optimum
    pruned = avoidopt.compile(_scene(district, culling={"rows_by_reach": True})).solve()
    assert pruned.status == "optimal" and pruned.nlp_key != sol.nlp_key
    assert abs(pruned.objective - alone.objective) <= 1e-6 * abs(alone.objective)
    assert np.max(np.abs(pruned.x[:, :3] - alone.x[:, :3])) < 0.05
    record = build_record(sol)
    out = [pv for pv in record["prohibited_volumes"] if not pv["in_model"]]
    assert len(out) == 100 and {pv["culled"]["reason"] for pv in out} == {CORRIDOR_REASON}
    # the certificate checks every building, not the model's one PV
    cert = certify(record)
    assert cert["passed"] and len(cert["clearance"]["pvs"]) == 101
    # one cycle on, from the plan: the corridor of the reference and the last plan
    again = problem.solve(x0=sol.x[3], u0=sol.u[3], t0_s=float(sol.t_s[3]))
    assert again.status == "optimal" and problem.model_pv_names == {"dome"}


def test_a_pv_the_plan_comes_near_joins_the_model_in_a_round():
    first = avoidopt.compile("hemisphere").solve()
    k = int(np.argmax(first.x[:, 2]))  # over the dome, far above the level reference
    top = first.x[k, :3] + np.array([0.0, 0.0, 45.0])
    assert np.min(np.linalg.norm(first.x_ref[:, :3] - top, axis=1)) > 150.0
    ball = {"name": "balloon", "kind": "ball", "center_m": top.tolist(), "radius_m": 30.0}
    problem = avoidopt.compile(_scene([ball], culling={"active_above": 0}))
    assert problem.model_pv_names == {"dome"}
    sol = problem.solve()
    assert sol.status == "optimal"
    assert sol.culling.rounds == (("balloon",),) and sol.culling.added == ("balloon",)
    assert problem.model_pv_names == {"dome", "balloon"}
    cert = certify(build_record(sol))
    assert cert["passed"]
    assert cert["clearance"]["pvs"]["balloon"]["min_m"] >= sol.tightening.margin_m


def test_a_solve_that_reaches_its_time_limit_adds_no_pv():
    """Its point is never flown and another round would have no time: no round (issue 45).

    Started on the hemisphere's plan, which passes 15 m under the balloon, and stopped
    by the time limit: before, the balloon joined and the solve ran again, as long again.
    """
    from avoidopt.guess import FromRecord

    first = avoidopt.compile("hemisphere").solve()
    k = int(np.argmax(first.x[:, 2]))
    top = first.x[k, :3] + np.array([0.0, 0.0, 45.0])
    ball = {"name": "balloon", "kind": "ball", "center_m": top.tolist(), "radius_m": 30.0}
    problem = avoidopt.compile(_scene([ball], culling={"active_above": 0}))
    start = FromRecord(first.x, first.u, first.u_f)
    sol = problem.solve(init=start, options={"max_wall_time": 1e-3})
    assert sol.termination == "time_limit" and sol.iterations <= 2
    assert sol.culling.rounds == () and problem.model_pv_names == {"dome"}
    # without the limit, the same start brings the balloon in, in a round
    sol = problem.solve(init=start)
    assert sol.status == "optimal" and sol.culling.added == ("balloon",)
