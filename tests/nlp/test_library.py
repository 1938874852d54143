"""cyipopt on CasADi's Ipopt or on its own: chosen, verified, recorded, and equivalent."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from avoidopt.nlp import library

SOLVE = """
import json, warnings
warnings.simplefilter("error", UserWarning) if {strict} else None
{before}
import avoidopt
from avoidopt.nlp import library
from avoidopt.records import build_record
out = {{"build": library.build().name, "ipopt": library.build().ipopt,
        "note": library.build().note}}
for name in ("hemisphere", "urban"):
    sol = avoidopt.compile(name).solve()
    out[name] = {{"status": sol.status, "objective": sol.objective, "x": sol.x.tolist(),
                  "versions": build_record(sol)["versions"]}}
print(json.dumps(out))
"""


def _run(build: str, before: str = "", strict: bool = True) -> dict:
    env = {**os.environ, library.ENV: build, "AVOIDOPT_CODEGEN": "off"}
    code = SOLVE.format(before=before, strict=strict)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def both():
    if library.casadi_library() is None:
        pytest.skip("this CasADi wheel has no Ipopt library")
    return _run("bundled"), _run("casadi")


def test_each_build_is_the_one_that_runs_and_is_recorded(both):
    bundled, casadi = both
    assert bundled["build"] == "bundled" and casadi["build"] == "casadi"
    # the versions are read from the banner of the Ipopt cyipopt called, not assumed
    assert bundled["ipopt"] != casadi["ipopt"]
    for run in both:
        v = run["hemisphere"]["versions"]
        assert v["ipopt_build"] == run["build"] and v["ipopt"] == run["ipopt"]
        assert v["mumps"].count(".") == 2


def test_both_builds_give_the_same_answer(both):
    bundled, casadi = both
    for name in ("hemisphere", "urban"):
        a, b = bundled[name], casadi[name]
        assert a["status"] == b["status"] == "optimal"
        assert a["objective"] == pytest.approx(b["objective"], rel=1e-6)
        xa, xb = np.array(a["x"]), np.array(b["x"])
        assert np.abs(xa[:, :3] - xb[:, :3]).max() < 1e-2  # m
        assert np.abs(xa[:, 3:5] - xb[:, 3:5]).max() < 1e-5  # rad
        assert np.abs(xa[:, 5] - xb[:, 5]).max() < 1e-3  # m/s


def test_cyipopt_imported_first_falls_back_with_a_warning():
    if library.casadi_library() is None:
        pytest.skip("this CasADi wheel has no Ipopt library")
    run = _run("casadi", before="import cyipopt", strict=False)
    assert run["build"] == "bundled" and "imported before avoidopt" in run["note"]
    assert run["hemisphere"]["versions"]["ipopt_build"] == "bundled"


def test_this_process_reports_its_build():
    b = library.build()
    assert b.name in library.CHOICES and b.ipopt.count(".") == 2
    assert b.linear_solver.startswith("MUMPS")


LAZY_SCIPY = """
import json, sys
import avoidopt
from avoidopt.nlp import library
library.load_cyipopt()
before = "scipy.stats" in sys.modules
sol = avoidopt.compile("hemisphere").solve()
after_solve = "scipy.stats" in sys.modules
from pyomo.common.dependencies import scipy, scipy_available
print(json.dumps({"scipy": "scipy" in sys.modules, "before": before, "after_solve": after_solve,
                  "status": sol.status, "available": bool(scipy_available),
                  "cdf": float(scipy.stats.norm.cdf(0.0))}))
"""


def test_loading_cyipopt_leaves_scipy_stats_to_pyomos_first_use():
    env = {**os.environ, "AVOIDOPT_CODEGEN": "off"}
    done = subprocess.run([sys.executable, "-c", LAZY_SCIPY], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = json.loads(done.stdout.strip().splitlines()[-1])
    assert run["scipy"] and not run["before"] and not run["after_solve"]
    assert run["status"] == "optimal"
    # Pyomo's deferred scipy resolves on first use, its submodules with it
    assert run["available"] and run["cdf"] == 0.5


CONSOLE = """
import json, os, sys

def report_and_exit(code, _exit=os._exit):  # the command line ends with os._exit
    interface = sys.modules.get("cyipopt.scipy_interface")
    print(json.dumps({"scipy": sorted(m for m in sys.modules if m.split(".")[0] == "scipy"),
                      "scipy_interface": getattr(interface, "SCIPY_INSTALLED", None)}))
    sys.stdout.flush()
    _exit(code)

os._exit = report_and_exit
sys.argv = ["avoidopt", "solve", "hemisphere", "-o", sys.argv[1]]
from avoidopt.launch import main
main()
"""

WHOLE = """
import json, sys
import numpy as np
import avoidopt
from avoidopt.nlp import library
library.load_cyipopt()
import cyipopt
res = cyipopt.minimize_ipopt(lambda x: float((x[0] - 2.0) ** 2), np.array([0.0]),
                             options={"print_level": 0, "sb": "yes"})
print(json.dumps({"scipy_interface": cyipopt.scipy_interface.SCIPY_INSTALLED,
                  "x": float(res.x[0])}))
"""


def test_the_console_script_solves_and_certifies_without_importing_scipy(tmp_path):
    env = {**os.environ, "AVOIDOPT_CODEGEN": "off"}
    done = subprocess.run([sys.executable, "-c", CONSOLE, str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = json.loads(done.stdout.strip().splitlines()[-1])
    assert run["scipy"] == []  # neither cyipopt's SciPy interface nor the trim loaded it
    assert run["scipy_interface"] is False  # cyipopt took its path for "no SciPy"
    record = json.loads((tmp_path / "result.json").read_text())
    assert record["status"] == "optimal"
    assert record["certificate"]["passed"]  # from the verifier's process, which has SciPy


def test_a_program_that_imports_avoidopt_gets_cyipopt_whole():
    done = subprocess.run([sys.executable, "-c", WHOLE], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = json.loads(done.stdout.strip().splitlines()[-1])
    assert run["scipy_interface"] is True
    assert run["x"] == pytest.approx(2.0, abs=1e-6)


BLAS = """
import ctypes, json
from pathlib import Path
import numpy

def threads(path, name="openblas_get_num_threads"):
    return int(getattr(ctypes.CDLL(path), name)())

def numpy_blas():
    maps = Path("/proc/self/maps").read_text().split()
    libs = sorted({{p for p in maps if "numpy.libs" in p and "openblas" in p}})
    if not libs:
        return None
    lib = ctypes.CDLL(libs[0])
    for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                 "openblas_get_num_threads"):
        if hasattr(lib, name):
            return int(getattr(lib, name)())
    return None

before = numpy_blas()
from avoidopt.nlp import library
build = library.build()
casadi = library.casadi_library().parent / library.CASADI_BLAS
print(json.dumps({{"recorded": build.to_record()["blas_threads"],
                   "casadi": threads(str(casadi)), "numpy": [before, numpy_blas()]}}))
"""


def _blas(**env) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in library.BLAS_THREAD_ENV}
    done = subprocess.run([sys.executable, "-c", BLAS.format()], env={**clean, **env},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_mumps_blas_runs_on_one_thread_and_numpy_keeps_its_own():
    if library.casadi_library() is None:
        pytest.skip("this CasADi wheel has no Ipopt library")
    run = _blas()
    assert run["recorded"] == "1" and run["casadi"] == 1
    before, after = run["numpy"]
    assert before is not None and before == after  # numpy's OpenBLAS is not MUMPS's: left as it was


def test_blas_threads_set_in_the_environment_are_kept():
    if library.casadi_library() is None:
        pytest.skip("this CasADi wheel has no Ipopt library")
    run = _blas(OPENBLAS_NUM_THREADS="2")
    assert run["casadi"] == 2 and run["recorded"] == "2 ($OPENBLAS_NUM_THREADS)"
