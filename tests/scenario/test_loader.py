import textwrap

import numpy as np
import pytest

import avoidopt
from avoidopt.errors import ScenarioError
from avoidopt.ocp import resolve
from avoidopt.scenario import (
    load_scenario,
    parse_scenario,
    portable,
    scenario_hash,
    validate_scenario,
)
from tests.conftest import ROOT, SCENARIOS

GOOD = textwrap.dedent("""\
    initial_state:
      zc_m: 150.0
      V_mps: 130.0
    prohibited_volumes:
      - kind: hemisphere
        center_m: [1500.0, 0.0, 0.0]
        radius_m: 250.0
""")


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_and_its_reference_penetrates(path):
    sc = load_scenario(path)
    data = resolve(sc)
    x_ref, _ = data.reference()
    gauges = [float(pv.gauge(x_ref[:, :3], data.t_s).min()) for pv in sc.pvs]
    if sc.simulation.pilot.kind == "pursuit":  # the threat comes later, once the pilot turns
        assert min(gauges) > 1.0
        return
    if path.stem == "buea-campus":  # a pass over a real district: no threat (its buildings
        assert min(gauges) > 1.0  # are all below the floor; a pass among them: issue 33)
        return
    assert min(gauges) < 1.0, "the reference trajectory must enter a PV"


def test_builtin_names_resolve():
    assert load_scenario("hemisphere").label == "hemisphere"


def test_defaults_follow_the_paper():
    sc = parse_scenario(GOOD)
    d = resolve(sc)
    assert d.N == 50 and d.dt_s == pytest.approx(0.4) and d.integrator == "rk2"
    assert np.degrees(d.u_ub[1]) == pytest.approx(20.0)
    assert np.degrees(d.x_ub[3]) == pytest.approx(20.0)
    assert d.xN_lb[2] == 50.0
    assert np.degrees([d.xN_lb[3], d.xN_ub[3]]) == pytest.approx([0.0, 5.0])
    assert list(d.Q) == [1.0] * 6 and list(d.R) == [1.0] * 3
    assert d.x_unit[0] == 1000.0  # positions in km in the cost


def test_scenario_is_frozen_and_hash_is_stable():
    a, b = parse_scenario(GOOD), parse_scenario(GOOD)
    assert scenario_hash(a) == scenario_hash(b)
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        a.horizon = None


def _problems(text, tmp_path, name="s.yaml"):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    return exc.value.problems


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_empty_file(tmp_path):
    (p,) = _problems("", tmp_path)
    assert "empty" in p.message


def test_invalid_yaml_names_line(tmp_path):
    (p,) = _problems("initial_state: {zc_m: 1\nfoo: [", tmp_path)
    assert "invalid YAML" in p.message and p.line is not None


def test_python_tag_is_refused(tmp_path):
    (p,) = _problems("initial_state: !!python/object/apply:os.system ['echo hi']\n", tmp_path)
    assert "invalid YAML" in p.message


def test_all_problems_at_once_with_paths_and_lines(tmp_path):
    text = textwrap.dedent("""\
        initial_state:
          zc_m: 150.0
          V_mps: -3
          colour: red
        horizon:
          N: many
        prohibited_volumes:
          - kind: hemisphere
            center_m: [0.0, 0.0, 0.0]
            radius_m: -5
          - kind: cylinder
            center_xy_m: [.nan, 0.0]
            radius_m: 10
    """)
    probs = _problems(text, tmp_path)
    by_path = {p.path: p for p in probs}
    assert by_path["initial_state.V_mps"].line == 3
    assert by_path["initial_state.colour"].line == 4
    assert "horizon.N" in by_path
    assert by_path["prohibited_volumes[0].radius_m"].line == 10
    assert any(p.startswith("prohibited_volumes[1].center_xy_m") for p in by_path)
    assert all(p.file.endswith("s.yaml") for p in probs)


def test_missing_required_field(tmp_path):
    probs = _problems("initial_state:\n  zc_m: 100\n", tmp_path)
    assert [p.path for p in probs] == ["initial_state.V_mps"]


def test_unknown_aircraft(tmp_path):
    (p,) = _problems("aircraft: a380-9000\n" + GOOD, tmp_path)
    assert p.path == "aircraft" and "unknown aircraft" in p.message and p.line == 1


def test_unknown_pv_kind(tmp_path):
    probs = _problems(GOOD.replace("hemisphere", "torus"), tmp_path)
    assert probs[0].path.startswith("prohibited_volumes[0]")


def test_non_convex_vertices_and_center_not_interior(tmp_path):
    text = GOOD + (
        "  - kind: polytope\n"
        "    vertices_m: [[0,0,0],[10,0,0],[0,10,0],[0,0,10],[1,1,1]]\n"
        "  - kind: polytope\n"
        "    A: [[1,0,0],[-1,0,0],[0,1,0],[0,-1,0],[0,0,1],[0,0,-1]]\n"
        "    b: [1,1,1,1,1,1]\n"
        "    center_m: [5, 0, 0]\n"
    )
    probs = _problems(text, tmp_path)
    assert {p.path for p in probs} == {"prohibited_volumes[1]", "prohibited_volumes[2]"}
    assert any("not convex" in p.message for p in probs)
    assert any("not interior" in p.message for p in probs)


def test_duplicate_names(tmp_path):
    text = GOOD.replace("  - kind", "  - name: a\n    kind") * 1
    text += "  - name: a\n    kind: cylinder\n    center_xy_m: [0, 500]\n    radius_m: 20\n"
    probs = _problems(text, tmp_path)
    assert probs[0].path == "prohibited_volumes[1].name"


def test_untrimmable_initial_input():
    sc = parse_scenario(GOOD.replace("V_mps: 130.0", "V_mps: 40.0"))
    with pytest.raises(ScenarioError, match="no trim"):
        resolve(sc)


def test_readme_example_scenario_is_valid():
    from tests.conftest import ROOT

    text = (ROOT / "README.md").read_text()
    block = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    # the example's footprint file is the shipped one, so read it as if it sat in scenarios/
    sc = parse_scenario(block, "README.md", base_dir=ROOT / "scenarios")
    # its ten PVs and the 1,236 convex pieces of buea-campus.geojson's 961 buildings
    assert len(sc.pvs) == 10 + 1236
    assert {"Old Library/1", "Old Library/2", "buea-campus-754278641"} <= {pv.name for pv in sc.pvs}
    assert {pv.kind for pv in sc.pvs} >= {"hemisphere", "box", "cylinder", "finite_cylinder",
                                           "ball", "ellipsoid", "polytope", "prism", "capsule"}


def test_portable_scenario_validates_with_no_file_and_is_the_same(tmp_path, monkeypatch):
    sc = load_scenario(ROOT / "scenarios" / "city-block.yaml")
    data = portable(sc)
    assert isinstance(data["aircraft"], dict) and "features" in data["footprints"][0]["geojson"]
    monkeypatch.chdir(tmp_path)
    again = validate_scenario(data, sc.source, None, sc.label)
    assert [pv.name for pv in again.pvs] == [pv.name for pv in sc.pvs]
    assert all(np.array_equal(a.center, b.center) for a, b in zip(again.pvs, sc.pvs, strict=True))
    assert again.aircraft_data == sc.aircraft_data
    bad = {**data, "aircraft": {**data["aircraft"], "mass_kg": "heavy"}}
    with pytest.raises(ScenarioError) as exc:
        validate_scenario(bad, "inline.yaml")
    assert any(p.path == "aircraft" and "mass_kg" in p.message for p in exc.value.problems)


def test_an_ipopt_number_in_exponent_form_is_a_number(tmp_path, capfd):
    """YAML 1.1 reads ``1e-7`` (no decimal point) as text; Ipopt refuses text for a Number
    option and prints a paragraph about types. The scenario takes it as the number."""
    path = tmp_path / "s.yaml"
    path.write_text(GOOD.replace("initial_state:", "horizon: {N: 4, tf_s: 4}\n"
                                 "solver: {ipopt: {tol: 1e-7, acceptable_tol: +2E-5, "
                                 "mu_strategy: adaptive}}\ninitial_state:"))
    sc = load_scenario(path)
    assert sc.solver.ipopt == {"tol": 1e-7, "acceptable_tol": 2e-5, "mu_strategy": "adaptive"}
    capfd.readouterr()
    assert avoidopt.compile(sc).solve().status == "optimal"
    out, err = capfd.readouterr()
    assert "not of type String" not in out + err


def test_a_yaml_alias_bomb_is_refused_at_once(tmp_path):
    """315 bytes of nested aliases stand for 10^7 values: 25 s and 2 GB before (row 8)."""
    levels = ['a: &a ["x","x","x","x","x","x","x","x","x","x"]']
    for prev, name in zip("abcdef", "bcdefg", strict=True):
        levels.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 10) + "]")
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(levels) + "\ninitial_state: {zc_m: 150, V_mps: 130}\n")
    with pytest.raises(ScenarioError, match="more than 1,000,000 values"):
        load_scenario(path)
    # an alias used honestly still loads
    path.write_text("initial_state: &s {zc_m: 150, V_mps: 130}\nprohibited_volumes:\n"
                    "  - {name: a, kind: ball, center_m: [1500, 0, 150], radius_m: 100}\n")
    assert load_scenario(path).pvs[0].name == "a"


def test_a_key_given_twice_is_an_error_with_its_line(tmp_path):
    """PyYAML keeps the last of two equal keys silently (issue 35, row 15)."""
    path = tmp_path / "dup.yaml"
    path.write_text("initial_state: {zc_m: 150, V_mps: 130}\nprohibited_volumes: []\n"
                    "initial_state: {zc_m: 900, V_mps: 130}\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    (p,) = exc.value.problems
    assert "duplicate key 'initial_state'" in str(p) and p.line == 3
    # nested too, and merge keys stay allowed
    path.write_text("initial_state: {zc_m: 150, V_mps: 130, zc_m: 200}\n")
    with pytest.raises(ScenarioError, match="duplicate key 'zc_m'"):
        load_scenario(path)
    path.write_text("base: &b {zc_m: 150, V_mps: 130}\ninitial_state: {<<: *b, zc_m: 200}\n"
                    "prohibited_volumes: []\n")
    with pytest.raises(ScenarioError, match="base"):  # an unknown key, not a duplicate
        load_scenario(path)
