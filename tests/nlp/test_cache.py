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


# ---- issue 35: the cache owns only what it made, and survives damage ----

def test_pruning_never_touches_what_the_cache_did_not_make(cache_dir, monkeypatch):
    """A shared folder: 40 user folders with files, 3 of them named like keys."""
    cache_dir.mkdir(parents=True)
    theirs = []
    for k in range(40):
        name = f"{k:032x}" if k < 3 else f"user-{k}"
        d = cache_dir / name
        d.mkdir()
        (d / "thesis.tex").write_text("precious")
        theirs.append(d)
    monkeypatch.setattr(cache, "MAX_ENTRIES", 1)
    avoidopt.compile("hemisphere")
    avoidopt.compile("polyhedron")  # a second entry: the first is pruned
    assert all((d / "thesis.tex").read_text() == "precious" for d in theirs)
    ours = [e for e in cache_dir.iterdir() if cache.is_entry(e)]
    assert len(ours) == 1


@pytest.mark.parametrize("damage", ["truncated tape", "empty tape", "meta a list",
                                    "truncated sparsity"])
def test_a_damaged_entry_is_discarded_with_one_warning_and_rebuilt(cache_dir, damage):
    avoidopt.compile("hemisphere")
    (entry,) = [e for e in cache_dir.iterdir() if cache.is_entry(e)]
    if damage == "truncated tape":
        data = (entry / "tape.npz").read_bytes()
        (entry / "tape.npz").write_bytes(data[: len(data) // 2])
    elif damage == "empty tape":
        (entry / "tape.npz").write_bytes(b"")
    elif damage == "meta a list":
        (entry / "meta.json").write_text("[1, 2]")
    else:
        data = (entry / "sparsity.npz").read_bytes()
        (entry / "sparsity.npz").write_bytes(data[:100])
    with pytest.warns(UserWarning, match="NLP cache: entry .* is damaged"):
        again = avoidopt.compile("hemisphere")
    assert not again.nlp.cached and again.solve().status == "optimal"
    assert avoidopt.compile("hemisphere").nlp.cached  # stored anew


def test_a_read_only_cache_is_used_read_only(cache_dir):
    import os
    import stat

    avoidopt.compile("hemisphere")
    (entry,) = [e for e in cache_dir.iterdir() if cache.is_entry(e)]
    modes = {p: p.stat().st_mode for p in [cache_dir, entry, *entry.iterdir()]}
    try:
        for p in modes:
            os.chmod(p, stat.S_IREAD | (stat.S_IEXEC if p.is_dir() else 0))
        if os.access(entry, os.W_OK):  # root ignores modes: make utime fail another way
            pytest.skip("running as root: the folder stays writable")
        again = avoidopt.compile("hemisphere")
        assert again.nlp.cached and again.solve().status == "optimal"
        avoidopt.compile("polyhedron")  # cannot be stored: compiled in memory
    finally:
        for p, mode in modes.items():
            os.chmod(p, mode)


def test_utime_refused_is_not_an_error(cache_dir, monkeypatch):
    """What a read-only file system does to utime (root or not)."""
    import os

    avoidopt.compile("hemisphere")

    def refuse(*_a, **_k):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(os, "utime", refuse)
    again = avoidopt.compile("hemisphere")
    assert again.nlp.cached


def test_a_truncated_library_is_never_loaded(cache_dir, monkeypatch):
    """Loading a truncated shared library ends the process with SIGBUS: it must be caught
    by its digest first, removed, and the NLP evaluated on CasADi's virtual machine."""
    from avoidopt.nlp import codegen

    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("AVOIDOPT_CODEGEN", "on")
    built = avoidopt.compile("hemisphere")
    assert built.nlp.backend == "c"
    lib = next(e for e in cache_dir.iterdir() if cache.is_entry(e)) / codegen.LIBRARY
    data = lib.read_bytes()
    # a new file in its place (this process maps the old one: truncating that in place
    # would bring the SIGBUS here)
    cut = lib.with_name("cut.so")
    cut.write_bytes(data[: len(data) // 3])
    import os

    os.replace(cut, lib)
    monkeypatch.setenv("AVOIDOPT_CODEGEN", "auto")
    again = avoidopt.compile("hemisphere")
    assert again.nlp.backend != "c" and not lib.exists()
    assert again.solve().status == "optimal"


def test_a_cache_folder_that_cannot_be_used_costs_speed_not_the_solve(tmp_path, monkeypatch):
    """A 300-character folder name: 'internal error: OSError: [Errno 36]', exit 3, before."""
    import warnings

    import avoidopt

    monkeypatch.setenv("AVOIDOPT_CACHE_DIR", str(tmp_path / ("c" * 300)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = avoidopt.compile("hemisphere").solve()
    assert sol.status == "optimal"
    assert any("cannot be used (File name too long)" in str(w.message) for w in caught)
