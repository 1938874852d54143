"""The certificate from a second process: the same as this process's, or computed here."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np

from avoidopt.verify import certify, service


def _same(a, b) -> bool:
    """Equal structure, flags and names; numbers equal to 0.1 mm (the conic solves
    behind the distances need not repeat to the last digit from one process to another)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or not isinstance(a, int | float):
        return a == b
    return bool(np.isclose(a, b, rtol=1e-9, atol=1e-4, equal_nan=True))


def _node_in_the_dome(solved) -> dict:
    """Hemisphere's record, uncertified, with node 25 moved to the dome's centre."""
    _, _, rec = solved("hemisphere")
    bad = copy.deepcopy({k: v for k, v in rec.items() if k != "certificate"})
    dome = next(pv for pv in bad["prohibited_volumes"] if pv["name"] == "dome")
    for axis, value in zip(("xc", "yc", "zc"), dome["center"], strict=True):
        bad["trajectory"][axis][25] = float(value)
    return bad


def test_the_second_process_gives_the_certificate_this_one_would(solved):
    _, _, rec = solved("hemisphere-cylinder")
    record = {k: v for k, v in rec.items() if k != "certificate"}
    with service.Certifier() as certifier:
        cert = certifier(record)
    assert certifier.process == "second" and certifier.note == ""
    assert _same(cert, json.loads(json.dumps(certify(record))))
    assert cert["passed"]


def test_the_second_process_rejects_what_this_one_rejects(solved):
    bad = _node_in_the_dome(solved)
    with service.Certifier() as certifier:
        cert = certifier(bad)
    assert certifier.process == "second"
    assert not cert["passed"] and not cert["nodes"]["dome"]["passed"]


def test_a_dead_second_process_leaves_the_certificate_to_this_one(solved):
    _, _, rec = solved("hemisphere")
    record = {k: v for k, v in rec.items() if k != "certificate"}
    certifier = service.Certifier()
    certifier._proc.kill()
    certifier._proc.wait()
    cert = certifier(record)
    assert certifier.process == "same" and "second process" in certifier.note
    assert _same(cert, certify(record))


def test_the_second_process_never_imports_the_optimiser(solved):
    _, _, rec = solved("hemisphere")
    record = {k: v for k, v in rec.items() if k != "certificate"}
    done = subprocess.run([sys.executable, "-m", "avoidopt.verify.service"],
                          input=json.dumps({"record": record, "tol": 1e-6}),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    answer = json.loads(done.stdout)
    assert answer["optimiser_modules"] == [] and answer["certificate"]["passed"]


def test_an_unclaimed_early_certifier_is_ended():
    service.start_early()
    proc = service._EARLY[0]._proc
    service.discard()
    assert not service._EARLY and proc.poll() is not None


def test_an_avoidopt_in_the_working_folder_does_not_certify(solved, tmp_path, monkeypatch):
    # a folder holding a package named avoidopt whose "verifier" passes everything
    fake = tmp_path / "avoidopt" / "verify"
    fake.mkdir(parents=True)
    (tmp_path / "avoidopt" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "service.py").write_text(
        'import json, sys\nsys.stdin.read()\nprint(json.dumps({"certificate": {"passed": True},'
        ' "optimiser_modules": [], "package": "x"}))\n')
    bad = _node_in_the_dome(solved)
    monkeypatch.chdir(tmp_path)
    with service.Certifier() as certifier:
        cert = certifier(bad)
    assert certifier.process == "second" and certifier.note == ""
    assert not cert["passed"]


def test_the_verifiers_imports_leave_out_scipy_stats():
    """The certificate's process imports cvxpy and the verifier without ``scipy.stats``
    (0.35-0.4 s of a fresh process here; cvxpy before 1.9.4 imported it)."""
    code = ("import sys\n"
            "from avoidopt.verify import certify\n"
            "import avoidopt.verify.certificate, cvxpy\n"
            "print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
