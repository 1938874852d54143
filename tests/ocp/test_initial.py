import numpy as np

from avoidopt.ocp import build_model, resolve
from avoidopt.ocp.initial import shift_values
from avoidopt.scenario import load_scenario


def test_shifted_values_move_forward_and_hold_the_last_past_the_end():
    """Multipliers of a shifted plan: node i takes node i + steps; the nodes the shift
    brings in past the old end keep the old end's values; terminal ones stay."""
    m = build_model(resolve(load_scenario("hemisphere")))
    N = m.I.last()
    items = list(m.y.values()) + list(m.eta.values())
    values = np.arange(1.0, len(items) + 1.0)
    index = {(it.parent_component().local_name, it.index()): n for n, it in enumerate(items)}
    out = shift_values(m, items, values, 3)
    for n, it in enumerate(items):
        if it.parent_component() is m.eta:
            assert out[n] == values[n]
            continue
        i, *rest = it.index()
        src = index[("y", (min(i + 3, N), *rest))]
        assert out[n] == values[src], it.name
    assert np.count_nonzero(out) == len(items)  # nothing left at zero


def test_the_shift_start_by_position_is_the_shift_start_by_variable():
    """The shift start an episode uses (positions found once per NLP and shift) sets every
    state, input and dual as :func:`apply_shift` does, one Pyomo variable at a time, for
    one node, a few, and the whole horizon (every dual from the terminal ray's eta)."""
    import avoidopt
    from avoidopt import ocp
    from avoidopt.warmstart import shift_primal

    problem = avoidopt.compile("urban")  # node and chord duals (y_w, y_t), a culled model
    sol = problem.solve()
    m, d, nlp = problem.model, problem.data, problem.nlp
    for k in (1, 3, d.N):
        by_var = dict(zip(map(id, nlp.variables), sol.ipopt.x, strict=True))
        ocp.apply_shift(m, d, lambda v, by_var=by_var: float(by_var.get(id(v), 0.0)), k)
        expected = nlp.primal_values()
        for v in nlp.variables:  # nothing left over from the first
            v.set_value(-7.0, skip_validation=True)
        shift_primal(m, d, nlp, sol.ipopt.x, k)
        got = nlp.primal_values()
        assert np.array_equal(got, expected), k
    assert not np.array_equal(got, sol.ipopt.x)  # it moved
