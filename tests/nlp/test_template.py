"""Templated functions against the flat SX graph of the same tape."""

import casadi as ca
import numpy as np
import pytest

import avoidopt
from avoidopt.nlp.tape import assemble
from avoidopt.nlp.template import templates


def _flat_reference(nlp):
    """f, g, gradient, Jacobian and Lagrangian Hessian straight from the flat SX tape."""
    m = nlp.m
    x, p, out = assemble(nlp.tape, nlp.tape.outputs[:1 + m])
    f, g = nlp.sense * out[0], out[1:]
    lam, sigma = ca.SX.sym("lam", m), ca.SX.sym("sigma")
    J = ca.jacobian(g, x)
    H = ca.tril(ca.hessian(sigma * f + ca.dot(lam, g), x)[0])
    fns = {"fn_f": ca.Function("f", [x, p], [f]),
           "fn_grad": ca.Function("grad", [x, p], [ca.gradient(f, x)]),
           "fn_g": ca.Function("g", [x, p], [g]),
           "fn_jac": ca.Function("jac_ref", [x, p], [J.nz[:]]),
           "fn_hess": ca.Function("hess_ref", [x, p, sigma, lam], [H.nz[:]])}
    return fns, J.sparsity().get_triplet(), H.sparsity().get_triplet()


@pytest.mark.parametrize("name", ["hemisphere", "urban", "four-cylinders-trap"])
def test_templated_functions_equal_the_flat_graph(name):
    nlp = avoidopt.compile(name).nlp
    ref, (jr, jc), (hr, hc) = _flat_reference(nlp)
    assert np.array_equal(nlp.jac_rows, jr) and np.array_equal(nlp.jac_cols, jc)
    assert np.array_equal(nlp.hess_rows, hr) and np.array_equal(nlp.hess_cols, hc)
    rng = np.random.default_rng(3)
    x0, p = np.nan_to_num(nlp.primal_values()), nlp.param_values()
    for _ in range(2):
        x = x0 * (1 + 0.01 * rng.normal(size=nlp.n)) + 0.01 * rng.normal(size=nlp.n)
        lam = rng.normal(size=nlp.m)
        for key, fn in ref.items():
            args = (x, p, 0.7, lam) if key == "fn_hess" else (x, p)
            want = np.asarray(fn(*args)).ravel()
            got = np.asarray(getattr(nlp, key)(*args)).ravel()
            assert got.shape == want.shape, key
            scale = max(1.0, np.abs(want).max())
            assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * scale), key


def test_intervals_share_one_template():
    problem = avoidopt.compile("hemisphere")
    nlp, N = problem.nlp, problem.data.N
    found = templates(nlp.tape.with_outputs(nlp.tape.outputs[1:1 + nlp.m]), nlp.m)
    names = {id(c): c.parent_component().local_name for c in nlp.constraints}
    by_rows = {}
    for t in found:
        first = {names[id(nlp.constraints[r])] for r in t.rows[0]}
        by_rows[frozenset(first)] = len(t.rows)
    # the continuity rows of one interval share its Runge-Kutta stages: one block per interval, and
    # every interval computes the same expression of its own variables
    assert by_rows[frozenset({"continuity"})] == N
    assert sum(len(t.rows) for t in found) < nlp.m  # blocks, not rows
    assert len(found) < 20
