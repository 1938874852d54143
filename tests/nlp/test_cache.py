import numpy as np
import pytest

import avoidopt
from avoidopt.nlp import cache


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", str(tmp_path / "c"))
    return tmp_path / "c"


def test_second_compile_loads_the_same_nlp(cache_dir):
    a = avoidopt.compile("hemisphere")
    assert not a.nlp.cached and len(list(cache_dir.iterdir())) == 1
    b = avoidopt.compile("hemisphere")
    assert b.nlp.cached
    assert [v.name for v in b.nlp.variables] == [v.name for v in a.nlp.variables]
    sa, sb = a.solve(), b.solve()
    assert sb.iterations == sa.iterations
    assert np.allclose(sb.x, sa.x, rtol=1e-10, atol=1e-8)
    # the loaded NLP is bound to b's own model
    assert all(v.model() is b.model for v in b.nlp.variables)


def test_different_structure_different_entry(cache_dir):
    avoidopt.compile("hemisphere")
    avoidopt.compile("polyhedron")
    assert len(list(cache_dir.iterdir())) == 2


def test_corrupt_entry_is_a_miss(cache_dir):
    avoidopt.compile("hemisphere")
    (entry,) = cache_dir.iterdir()
    (entry / "meta.json").write_text("{not json")
    again = avoidopt.compile("hemisphere")
    assert not again.nlp.cached and again.solve().status == "optimal"


def test_cache_off(monkeypatch, tmp_path):
    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", "off")
    assert cache.default_cache_dir() is None
    assert not avoidopt.compile("hemisphere").nlp.cached


def test_moved_pv_reuses_the_compiled_nlp(cache_dir, monkeypatch):
    """PV centres and shapes are parameters: a moved and resized dome loads the cached NLP
    and solves exactly as a fresh compile does."""
    from avoidopt.scenario import load_scenario, scenario_with

    avoidopt.compile("hemisphere")
    moved = scenario_with(load_scenario("hemisphere"), {"prohibited_volumes": [{
        "name": "dome", "kind": "hemisphere", "center_m": [1650.0, 100.0, 0.0],
        "radius_m": 280.0}]})
    cached = avoidopt.compile(moved)
    assert cached.nlp.cached and len(list(cache_dir.iterdir())) == 1
    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", "off")
    fresh = avoidopt.compile(moved)
    assert not fresh.nlp.cached
    a, b = cached.solve(), fresh.solve()
    assert a.status == b.status == "optimal" and a.iterations == b.iterations
    assert np.allclose(a.x, b.x, rtol=1e-10, atol=1e-8)


def test_entry_holds_the_tape_and_a_damaged_tape_is_a_miss(cache_dir):
    avoidopt.compile("hemisphere")
    (entry,) = cache_dir.iterdir()
    assert {p.name for p in entry.iterdir()} == {"tape.npz", "sparsity.npz", "meta.json"}
    assert sum(p.stat().st_size for p in entry.iterdir()) < 2_000_000
    with np.load(entry / "tape.npz") as z:
        tape = {k: z[k] for k in z.files}
    tape["args"] = tape["args"][::-1].copy()  # same size, wrong graph
    np.savez(entry / "tape.npz", **tape)
    again = avoidopt.compile("hemisphere")
    assert not again.nlp.cached and again.solve().status == "optimal"
    assert avoidopt.compile("hemisphere").nlp.cached  # the damaged entry was replaced
    (entry / "tape.npz").write_bytes(b"truncated")
    assert not avoidopt.compile("hemisphere").nlp.cached
    assert avoidopt.compile("hemisphere").nlp.cached
