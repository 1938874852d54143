import numpy as np
import pyomo.core.expr as EXPR  # noqa: N812 (Pyomo's own convention)
import pyomo.environ as pyo
import pytest
from scipy.sparse import coo_matrix

import avoidopt
from avoidopt.errors import CompileError
from avoidopt.nlp import IPOPT_STATUS, compile_model, from_ipopt, load_into_model, solve_nlp
from avoidopt.nlp.compile import Recorder


def _dense_jac(nlp, x, p):
    vals = np.asarray(nlp.fn_jac(x, p)).ravel()
    return coo_matrix((vals, (nlp.jac_rows, nlp.jac_cols)), shape=(nlp.m, nlp.n)).toarray()


def _dense_hess(nlp, x, p, sigma, lam):
    vals = np.asarray(nlp.fn_hess(x, p, sigma, lam)).ravel()
    L = coo_matrix((vals, (nlp.hess_rows, nlp.hess_cols)), shape=(nlp.n, nlp.n)).toarray()
    return L + L.T - np.diag(np.diag(L))


def _check_derivatives(nlp, x, p, rng, n_dirs=4):
    f = lambda z: float(nlp.fn_f(z, p))  # noqa: E731
    g = lambda z: np.asarray(nlp.fn_g(z, p)).ravel()  # noqa: E731
    grad = np.asarray(nlp.fn_grad(x, p)).ravel()
    J = _dense_jac(nlp, x, p)
    lam = rng.normal(size=nlp.m)
    sigma = 0.7
    H = _dense_hess(nlp, x, p, sigma, lam)
    assert np.all(nlp.hess_rows >= nlp.hess_cols), "Hessian must be lower-triangular"
    scale = np.maximum(np.abs(x), 1.0)
    for _ in range(n_dirs):
        v = rng.normal(size=nlp.n) * scale
        h = 1e-6
        fd_f = (f(x + h * v) - f(x - h * v)) / (2 * h)
        assert grad @ v == pytest.approx(fd_f, rel=1e-5, abs=1e-6)
        fd_g = (g(x + h * v) - g(x - h * v)) / (2 * h)
        assert np.allclose(J @ v, fd_g, rtol=1e-5, atol=1e-6 * np.abs(fd_g).max())

        def grad_l(z):
            return sigma * np.asarray(nlp.fn_grad(z, p)).ravel() + _dense_jac(nlp, z, p).T @ lam

        fd_h = (grad_l(x + h * v) - grad_l(x - h * v)) / (2 * h)
        assert np.allclose(H @ v, fd_h, rtol=1e-4, atol=1e-5 * max(np.abs(fd_h).max(), 1.0))


@pytest.mark.parametrize("name", ["hemisphere", "urban"])
def test_compiled_derivatives_match_finite_differences(name):
    problem = avoidopt.compile(name)
    nlp = problem.nlp
    rng = np.random.default_rng(42)
    x0 = np.nan_to_num(nlp.primal_values())
    lb, ub = nlp.variable_bounds()
    for _ in range(2):
        # a random interior point: Ipopt evaluates only inside the bounds
        x = x0 + rng.normal(size=nlp.n) * np.maximum(np.abs(x0), 1e-2) * 0.01
        x = np.clip(x, lb + 1e-3 * (ub - lb).clip(max=1), ub - 1e-3 * (ub - lb).clip(max=1))
        _check_derivatives(nlp, x, nlp.param_values(), rng)


def _toy():
    m = pyo.ConcreteModel()
    m.x = pyo.Var([0, 1, 2], bounds=(0.1, 5.0), initialize=1.0)
    m.k = pyo.Var(initialize=2.0)
    m.k.fix()
    m.p = pyo.Param(mutable=True, initialize=1.5)
    m.e = pyo.Expression(expr=pyo.sin(m.x[0]) * pyo.exp(m.x[1] / 3) + m.x[2] ** m.p)
    m.c1 = pyo.Constraint(expr=m.e + pyo.log(m.x[0]) - pyo.sqrt(m.x[1]) >= -10)
    m.c2 = pyo.Constraint(expr=pyo.inequality(-1.0, pyo.tan(m.x[2] / 4) - m.k * m.x[0], 3.0))
    m.c3 = pyo.Constraint(expr=m.x[0] + m.x[1] == m.p * 2)
    m.c4 = pyo.Constraint(expr=abs(m.x[1] - 1) + pyo.cos(m.x[2]) ** 2 / (1 + m.x[0]) <= 4)
    m.obj = pyo.Objective(expr=(m.x[0] - 2) ** 2 + m.e ** 2 - m.x[2], sense=pyo.minimize)
    return m


def test_toy_model_every_expression_type():
    m = _toy()
    nlp = compile_model(m)
    assert nlp.n == 3 and nlp.m == 4 and len(nlp.params) == 2  # p and the fixed k
    rng = np.random.default_rng(0)
    x = np.array([0.7, 1.8, 2.2])  # away from the kink of abs
    p = nlp.param_values()
    assert float(nlp.fn_f(x, p)) == pytest.approx(
        (0.7 - 2) ** 2 + (np.sin(0.7) * np.exp(1.8 / 3) + 2.2**1.5) ** 2 - 2.2)
    _check_derivatives(nlp, x, p, rng)


def test_parameters_change_without_recompiling():
    m = _toy()
    nlp = compile_model(m)
    res = solve_nlp(nlp)
    assert res.status == "optimal"
    load_into_model(m, nlp, res)
    assert pyo.value(m.x[0] + m.x[1]) == pytest.approx(3.0, abs=1e-7)
    m.p = 2.0
    res = solve_nlp(nlp)
    load_into_model(m, nlp, res)
    assert pyo.value(m.x[0] + m.x[1]) == pytest.approx(4.0, abs=1e-7)
    assert m.c3 in m.dual and m.x[0] in m.ipopt_zL_out


def test_maximise_and_unsupported():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, 2), initialize=0.5)
    m.o = pyo.Objective(expr=m.x * (2 - m.x), sense=pyo.maximize)
    nlp = compile_model(m)
    res = solve_nlp(nlp)
    assert res.status == "optimal" and res.objective == pytest.approx(1.0)
    m2 = pyo.ConcreteModel()
    m2.x = pyo.Var()
    with pytest.raises(CompileError):
        compile_model(m2)


def test_status_table():
    assert from_ipopt(0) == "optimal"
    assert from_ipopt(-1) == "iteration_limit"
    assert from_ipopt(-5) == "time_limit" and from_ipopt(-4) == "time_limit"
    assert from_ipopt(2) == "infeasible" and from_ipopt(-2) == "infeasible"
    assert from_ipopt(-13) == "error" and from_ipopt(12345) == "error"
    assert from_ipopt(5) == "stopped"  # User_Requested_Stop: the caller's stop flag
    assert set(IPOPT_STATUS.values()) <= {"optimal", "acceptable", "infeasible",
                                          "iteration_limit", "time_limit", "stopped",
                                          "error"}


def test_iteration_limit_is_a_status_not_a_crash():
    problem = avoidopt.compile("hemisphere")
    sol = problem.solve(options={"max_iter": 3})
    assert sol.status == "iteration_limit" and sol.iterations == 3


def test_bad_ipopt_option_is_input_error():
    from avoidopt.errors import InputError

    problem = avoidopt.compile("hemisphere")
    with pytest.raises(InputError, match="solver.ipopt.no_such_option"):
        problem.solve(options={"no_such_option": 1})


def test_scaling_suffix_reaches_ipopt():
    problem = avoidopt.compile("hemisphere")
    nlp = problem.nlp
    names = [v.name for v in nlp.variables]
    assert nlp.x_scaling[names.index("x[7,zc]")] == 1e-3
    assert nlp.x_scaling[names.index("x[7,V]")] == 1e-2
    assert nlp.x_scaling[names.index("x[7,gamma]")] == 1.0
    scaled = problem.solve()
    unscaled = problem.solve(options={"nlp_scaling_method": "gradient-based"})
    assert scaled.status == unscaled.status == "optimal"
    assert scaled.objective == pytest.approx(unscaled.objective, rel=1e-6)
    assert scaled.iterations < unscaled.iterations  # 13 against 34 on this machine


def test_wall_time_limit_is_a_status(tmp_path):
    from avoidopt.scenario import load_scenario, scenario_with

    sc = scenario_with(load_scenario("urban"), {"solver": {"max_wall_time_s": 0.01}})
    sol = avoidopt.compile(sc).solve()
    assert sol.status == "time_limit"


def test_nan_in_the_callbacks_is_a_status_not_a_crash():
    """A corrupt parameter makes every evaluation NaN: Ipopt stops, the solve says error."""
    import avoidopt
    from avoidopt.records import build_record

    problem = avoidopt.compile("hemisphere")
    # (a PV parameter is refused before the solve: tests/test_extension.py) the reference
    # of the cost is a parameter too, and the next solve does not reset it
    problem.model.x_ref[10, "xc"] = float("nan")
    sol = problem.solve(soft_fallback=False)
    assert sol.status == "error" and "nvalid number" in sol.message
    rec = build_record(sol)
    assert rec["status"] == "error" and not rec["certificate"]["passed"]


def test_exception_in_a_callback_is_a_status(monkeypatch):
    import avoidopt
    from avoidopt.nlp import ipopt

    problem = avoidopt.compile("hemisphere")

    def broken(self, x):
        raise FloatingPointError("evaluation failed")

    monkeypatch.setattr(ipopt._Callbacks, "constraints", broken)
    sol = problem.solve(soft_fallback=False)
    assert sol.status == "error" and "evaluation failed" in sol.message


def test_max_min_and_shared_subexpressions():
    m = pyo.ConcreteModel()
    m.x = pyo.Var([0, 1], bounds=(-3, 3), initialize=0.2)
    m.e = pyo.Expression(expr=pyo.exp(m.x[0]) * m.x[1])
    m.c = pyo.Constraint(expr=EXPR.MaxExpression((m.x[0], m.x[1], 0.5))
                         + EXPR.MinExpression((m.x[0], -m.x[1])) + m.e <= 2)
    m.o = pyo.Objective(expr=m.e + m.e ** 2)
    nlp = compile_model(m)
    x = np.array([0.3, -1.1])
    g = float(nlp.fn_g(x, nlp.param_values()))
    assert g == pytest.approx(max(0.3, -1.1, 0.5) + min(0.3, 1.1) + np.exp(0.3) * -1.1)
    tape = Recorder()
    tape.ref(m.o.expr)
    assert tape.kind.count("unary") == 1  # exp(x0) * x1 is recorded once, used twice
