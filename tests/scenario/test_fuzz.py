"""Fuzzing the bad-input contract: whatever the input, a Scenario or a ScenarioError whose
every problem names the file and a key path; never another exception, never a hang."""

import copy

import numpy as np
import yaml
from hypothesis import example, given
from hypothesis import strategies as st

from avoidopt.errors import ScenarioError, ShapeError
from avoidopt.scenario import parse_scenario
from avoidopt.shapes import Polytope

BASE = {
    "initial_state": {"zc_m": 150.0, "V_mps": 130.0, "chi_deg": 0.0},
    "initial_input": {"mu_deg": 10.0},
    "horizon": {"N": 20, "tf_s": 20.0},
    "prohibited_volumes": [
        {"kind": "hemisphere", "center_m": [1500.0, 0.0, 0.0], "radius_m": 250.0},
        {"kind": "box", "center_m": [0.0, 900.0, 50.0], "size_m": [40.0, 40.0, 100.0]},
        {"kind": "polytope", "vertices_m": [[0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 100]]},
    ],
    "simulation": {"pilot": {"kind": "pursuit", "target": "hemisphere-0"}},
}

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _assert_contract(text: str) -> None:
    try:
        parse_scenario(text, file="fuzz.yaml")
    except ScenarioError as exc:
        assert exc.problems
        for p in exc.problems:
            assert p.file == "fuzz.yaml" and p.message
            assert "\n" not in str(p)


@given(st.data())
def test_mutated_scenarios_keep_the_contract(data):
    doc = copy.deepcopy(BASE)
    paths = [p for p in _paths(doc) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:  # an earlier mutation may have removed or replaced the path
            try:
                parent = parent[k]
            except (KeyError, IndexError, TypeError):
                parent = None
            if not isinstance(parent, dict | list):
                break
        else:
            if isinstance(parent, dict | list):
                action = data.draw(st.sampled_from(["replace", "delete", "add"]))
                key = path[-1]
                if isinstance(parent, list) and not (isinstance(key, int) and key < len(parent)):
                    continue  # the path now runs through a list of another length
                if action == "replace" and (isinstance(parent, dict) or key < len(parent)):
                    parent[key] = data.draw(values)
                elif action == "delete" and isinstance(parent, dict):
                    parent.pop(key, None)
                elif isinstance(parent, dict):
                    parent[data.draw(st.text(max_size=8))] = data.draw(values)
    _assert_contract(yaml.safe_dump(doc, allow_unicode=True))


@given(st.text(max_size=200))
def test_arbitrary_text_keeps_the_contract(text):
    _assert_contract(text)


@given(st.lists(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), min_size=0,
                max_size=9))
@example(vertices=[[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [683.0, 1.0, 0.0],
                   [1.192092896e-07, 0.0, 0.0]])  # found by the thorough run: a sliver
def test_vertex_sets_give_a_polytope_or_a_shape_error(vertices):
    try:
        pv = Polytope.from_vertices(np.array(vertices, float).reshape(-1, 3)).canonical("p")
    except ShapeError:
        return
    assert pv.gauge(pv.center) < 1.0  # the centre is interior
    for v in vertices:  # every vertex in the closed polytope
        assert pv.gauge(np.asarray(v)) <= 1.0 + 1e-6


@given(st.lists(st.lists(st.floats(-10, 10), min_size=3, max_size=3), min_size=1, max_size=8),
       st.lists(st.floats(-10, 10), min_size=8, max_size=8))
@example(A=[[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [7.8e-73, 0.0, -2.1e-254], [-1.0, 0.0, -1.0]],
         b=[0.0] * 8)  # found by the thorough run: LP failure on a nearly-zero row
def test_halfspace_sets_give_a_polytope_or_a_shape_error(A, b):
    A = np.array(A, float)
    b = np.array(b[: len(A)], float)
    try:
        pv = Polytope.from_halfspaces(A, b).canonical("p")
    except ShapeError:
        return
    assert pv.gauge(pv.center) < 1.0
    assert np.isfinite(pv.radius_m) or np.isinf(pv.radius_m)
