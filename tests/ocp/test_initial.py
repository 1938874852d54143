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
