from dataclasses import replace

import numpy as np
import pyomo.environ as pyo
import pytest

import avoidopt
from avoidopt.aircraft import INPUT_NAMES, STATE_NAMES
from avoidopt.nlp import compile_model
from avoidopt.ocp import apply_reference, build_model, resolve, set_initial_condition, set_pv
from avoidopt.ocp.polar import layout
from avoidopt.ocp.readout import duals
from avoidopt.scenario import load_scenario, scenario_with


def _count(m, kind):
    return sum(1 for _ in m.component_data_objects(kind, active=True))


def test_components_are_named_for_the_mathematics():
    m = build_model(resolve(load_scenario("urban")))
    for name in ("x", "u", "u_f", "y", "eta", "y_w", "eta_w", "x_init", "u_init", "x_ref",
                 "u_ref", "pv_center", "pv_G", "initial_state", "continuity", "input_rate",
                 "gamma_rate", "node_exclusion", "node_polar", "terminal_ray_offset",
                 "terminal_ray_direction", "terminal_polar", "terminal_steady", "cost"):
        assert hasattr(m, name), name
    # the finite cylinder has two atoms, so it gets atom scales t and a total
    assert len(m.node_polar_total) == 51 and len(m.terminal_polar_total) == 1


def test_hemisphere_sizes():
    # 51 x 6 states, 50 x 3 inputs, 3 terminal inputs, 51 x 3 node duals, 3 terminal duals
    m = build_model(resolve(load_scenario("hemisphere")))
    assert _count(m, pyo.Var) == 306 + 150 + 3 + 153 + 3
    # 6 initial, 300 continuity, 51 x 3 input rates, 50 gamma rates, 51 exclusions,
    # 50 between nodes, 51 polar, terminal: offset, direction, polar, 3 steady
    assert _count(m, pyo.Constraint) == 6 + 300 + 153 + 50 + 51 + 50 + 51 + 1 + 1 + 1 + 3
    # nodes only, as in the paper: no chord constraints
    sc = scenario_with(load_scenario("hemisphere"), {"safety": {"between_nodes": False}})
    m = build_model(resolve(sc))
    assert _count(m, pyo.Constraint) == 6 + 300 + 153 + 50 + 51 + 51 + 1 + 1 + 1 + 3


@pytest.mark.parametrize("integrator", ["euler", "rk2", "rk4"])
def test_reference_satisfies_continuity(integrator):
    sc = scenario_with(load_scenario("hemisphere"), {"horizon": {"integrator": integrator}})
    data = resolve(sc)
    m = build_model(data)
    set_initial_condition(m, data, data.x0, data.u0)
    apply_reference(m)
    # evaluate through the compiled NLP: Pyomo's own value() walks the RK4 stage DAG as a tree
    nlp = compile_model(m)
    p = nlp.param_values()
    g = np.asarray(nlp.fn_g(np.nan_to_num(nlp.primal_values()), p)).ravel()
    lbg, ubg = nlp.constraint_bounds(p)
    rows = [k for k, c in enumerate(nlp.constraints)
            if c.parent_component() in (m.continuity, m.initial_state)]
    assert len(rows) == 306
    assert np.abs(g[rows] - ubg[rows]).max() < 1e-8 and np.array_equal(lbg[rows], ubg[rows])


def test_terminal_bounds_and_rates_from_the_paper():
    m = build_model(resolve(load_scenario("hemisphere")))
    N = m.I.last()
    assert m.x[N, "zc"].lb == 50.0
    assert np.degrees([m.x[N, "gamma"].lb, m.x[N, "gamma"].ub]) == pytest.approx([0.0, 5.0])
    assert np.degrees(m.u[0, "mu"].ub) == pytest.approx(20.0)
    assert np.degrees(m.x[3, "gamma"].ub) == pytest.approx(20.0)


def test_resolve_without_rebuild_moves_with_new_state():
    problem = avoidopt.compile("hemisphere")
    nlp_id = id(problem.nlp)
    a = problem.solve()
    x0 = problem.data.x0.copy()
    x0[1] -= 60.0  # start 60 m to the right
    b = problem.solve(x0=x0)
    assert id(problem.nlp) == nlp_id
    assert a.status == b.status == "optimal"
    assert b.x[0, 1] == pytest.approx(-60.0)
    assert not np.allclose(a.x, b.x)
    # the reference follows the new state
    assert b.x_ref[0, 1] == pytest.approx(-60.0)


def test_solution_in_pyomo_after_solve():
    problem = avoidopt.compile("hemisphere")
    sol = problem.solve()
    m = problem.model
    N = m.I.last()
    assert pyo.value(m.x[N, "V"]) == pytest.approx(sol.x[-1, 5])
    assert pyo.value(m.u_f["mu"]) == pytest.approx(0.0, abs=1e-6)  # wings level at the end
    # the node dual is a certificate: (p - c)^T y >= 1 and y in the polar set
    pv = problem.data.pvs[0]
    for i in m.I:
        y = sol.y[pv.name][i]
        d = sol.x[i, :3] - pv.center
        assert d @ y >= 1 - 1e-6
        assert np.linalg.norm(np.linalg.solve(pv.atoms[0].H.T, y)) <= 1 + 1e-6
    assert set(STATE_NAMES) == set(m.S) and set(INPUT_NAMES) == set(m.C)


def test_primal_exclusion_form_agrees():
    # the primal form has no hyperplane for the chord: it applies with nodes-only safety
    sc = scenario_with(load_scenario("hemisphere"), {"safety": {"between_nodes": False}})
    dual = avoidopt.compile(sc).solve()
    sc2 = scenario_with(sc, {"solver": {"exclusion": "primal"}})
    problem = avoidopt.compile(sc2)
    assert len(problem.model.y_w) == 0
    between = scenario_with(sc2, {"safety": {"between_nodes": True}})
    assert len(avoidopt.compile(between).model.y_w) == 153  # back to the dual form
    primal = problem.solve()
    assert primal.status == "optimal"
    assert primal.objective == pytest.approx(dual.objective, rel=1e-4)


def test_zero_initialisation_reaches_the_same_solution():
    problem = avoidopt.compile("hemisphere")
    ref = problem.solve(init="reference")
    zero = problem.solve(init="zero")
    assert zero.status == "optimal"
    assert zero.objective == pytest.approx(ref.objective, rel=1e-4)


_ZEROS = """initial_state: {{xc_m: -3000, zc_m: 400, V_mps: 130}}
horizon: {{N: 4, tf_s: 4}}
prohibited_volumes:
  - {{name: box, kind: box, center_m: [0, 0, 400], size_m: [300, 200, 150], yaw_deg: {yaw}}}
  - {{name: mast, kind: cylinder, center_xy_m: [0, 600], radius_m: 50}}
"""


def _zeros_data(tmp_path, yaw: float):
    path = tmp_path / f"zeros-{yaw}.yaml"
    path.write_text(_ZEROS.format(yaw=yaw))
    return resolve(load_scenario(path))


def test_exact_zeros_of_the_polar_map_leave_no_zero_entries(tmp_path):
    """An axis-aligned box and an infinite cylinder: G has exact zeros, and the compiled
    Jacobian and Hessian have no entry that is zero at two random points (each would be
    a term 0 * w, evaluated and copied into Ipopt at every iteration for nothing)."""
    m = build_model(_zeros_data(tmp_path, 0.0))
    assert not m.polar_pattern["box"].all() and m.polar_axes["mast"] == ("x", "y")
    nlp = compile_model(m)
    p = nlp.param_values()
    rng = np.random.default_rng(3)
    jac, hess = [], []
    for _ in range(2):
        x = rng.normal(size=nlp.n)
        jac.append(np.asarray(nlp.fn_jac(x, p)).ravel())
        hess.append(np.asarray(nlp.fn_hess(x, p, 1.0, rng.normal(size=nlp.m))).ravel())
    assert not np.any((jac[0] == 0.0) & (jac[1] == 0.0))
    assert not np.any((hess[0] == 0.0) & (hess[1] == 0.0))


def test_set_pv_moves_a_pv_and_refuses_a_rotated_one(tmp_path):
    data = _zeros_data(tmp_path, 0.0)
    m = build_model(data)
    box = next(pv for pv in data.pvs if pv.name == "box")
    set_pv(m, replace(box, center=box.center + np.array([50.0, 0.0, 0.0])))
    assert pyo.value(m.pv_center["box", "x"]) == pytest.approx(box.center[0] + 50.0)
    turned = next(pv for pv in _zeros_data(tmp_path, 30.0).pvs if pv.name == "box")
    with pytest.raises(ValueError, match="box.*build a new model"):
        set_pv(m, turned)
    # built for the turned box, the model takes the axis-aligned one (its zeros are zeros)
    set_pv(build_model(_zeros_data(tmp_path, 30.0)), box)


def test_the_polar_map_parameter_has_its_nonzero_entries_only(tmp_path):
    """Writing an entry of G the model has no term for is an error, not a change the
    model would ignore; the duals read back from the model use the same G."""
    data = _zeros_data(tmp_path, 0.0)
    m = build_model(data)
    box = next(pv for pv in data.pvs if pv.name == "box")
    G = layout(box).G
    zero = next((a, d) for n, d in enumerate(m.D) for a in range(G.shape[1]) if G[n, a] == 0)
    with pytest.raises(KeyError):
        m.pv_G["box", zero[0], zero[1]] = 1.0
    assert len(m.pv_G) == sum(int(np.count_nonzero(layout(pv).G)) for pv in data.pvs)
    for v in m.eta_w.values():
        v.set_value(0.5)
    _, eta = duals(m)
    w = np.array([m.eta_w["box", a].value for a in range(G.shape[1])])
    assert np.allclose(eta["box"], w @ G.T)
