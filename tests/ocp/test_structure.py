"""The structure key: what shapes the NLP is in it, what only sets values is not."""

from dataclasses import fields, replace

import numpy as np
import pytest

from avoidopt.nlp import compile_model
from avoidopt.nlp.cache import structure_key
from avoidopt.ocp import OCPData, build_model, resolve
from avoidopt.scenario import load_scenario


@pytest.fixture(scope="module")
def data():
    return resolve(load_scenario("hemisphere-cylinder"))


def _tape(data):
    tape = compile_model(build_model(data)).tape
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in tape.arrays().items()}


def test_every_field_is_either_structure_or_value(data):
    names = {f.name for f in fields(OCPData)}
    assert names >= OCPData.VALUE_FIELDS
    assert set(data.structure()) == names - OCPData.VALUE_FIELDS


def test_value_fields_leave_the_compiled_nlp_unchanged(data):
    """Changing any value field changes no expression of the NLP (only parameters/bounds)."""
    base = _tape(data)
    changed = {"x0": data.x0 + 7.0, "u0": data.u0 * 0.9, "x_lb": data.x_lb - 1.0,
               "x_ub": data.x_ub + 1.0, "u_lb": data.u_lb - 0.01, "u_ub": data.u_ub + 0.01,
               "xN_lb": data.xN_lb - 1.0, "xN_ub": data.xN_ub + 1.0,
               "margin_m": data.margin_m + 5.0}
    assert set(changed) == OCPData.VALUE_FIELDS
    for name, value in changed.items():
        other = replace(data, **{name: value})
        assert other.structure() == data.structure()
        assert _tape(other) == base, name


@pytest.mark.parametrize("change", [
    {"N": 40}, {"integrator": "rk4"}, {"between_nodes": False}, {"soft_penalty": 10.0},
    {"u_rate": np.array([0.1, 0.2, 0.3])}, {"Q": "double"},
])
def test_structure_fields_change_the_key(data, change):
    if change.get("Q") == "double":
        change = {"Q": 2.0 * data.Q + 1.0}
    other = replace(data, **change)
    assert structure_key(other.structure()) != structure_key(data.structure())


def test_moved_pvs_share_the_key_renamed_ones_do_not(data):
    moved = tuple(replace(pv, center=pv.center + 100.0) for pv in data.pvs)
    renamed = tuple(replace(pv, name=pv.name + "-2") for pv in data.pvs)
    assert structure_key(replace(data, pvs=moved).structure()) == \
        structure_key(data.structure())
    assert structure_key(replace(data, pvs=renamed).structure()) != \
        structure_key(data.structure())


def test_a_turned_pv_changes_the_key(tmp_path):
    """Same names and atoms, but the box's polar map has its exact zeros elsewhere: the
    model leaves out other terms, so a cached NLP of the one must not serve the other."""
    keys, tapes = [], []
    for yaw in (0.0, 30.0):
        path = tmp_path / f"box-{yaw}.yaml"
        path.write_text("initial_state: {xc_m: -3000, zc_m: 400, V_mps: 130}\n"
                        "horizon: {N: 4, tf_s: 4}\nprohibited_volumes:\n"
                        "  - {name: box, kind: box, center_m: [0, 0, 400], "
                        f"size_m: [300, 200, 150], yaw_deg: {yaw}}}\n")
        data = resolve(load_scenario(path))
        keys.append(structure_key(data.structure()))
        tapes.append(_tape(data))
    assert keys[0] != keys[1]
    assert tapes[0] != tapes[1]
