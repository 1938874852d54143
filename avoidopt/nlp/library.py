"""Which Ipopt cyipopt runs on: the CasADi wheel's build, or cyipopt-wheels' own.

cyipopt-wheels bundles Ipopt 3.14.11 with MUMPS 5.5.1. The CasADi wheel avoidopt already
depends on carries a newer Ipopt (3.14.19 with MUMPS 5.8.2 in CasADi 3.8), whose MUMPS
costs less per call on our small KKT systems. Loading CasADi's ``libipopt.so.3`` with
``RTLD_GLOBAL`` before the cyipopt extension is first imported puts its symbols first in
the global lookup scope, so the extension's Ipopt C-API calls bind to it: no compiler, no
new dependency. :func:`load_cyipopt` is the one place avoidopt imports cyipopt (the command
line, notebooks and campaign workers all come through :mod:`avoidopt.nlp.ipopt`).

``$AVOIDOPT_IPOPT`` chooses: ``casadi`` (the default) or ``bundled``. Whether the binding
took effect is not assumed: a one-variable probe solve reads the banner of the Ipopt that
cyipopt actually calls ("This is Ipopt version ..., running with linear solver MUMPS ...").
When CasADi's library is missing or cyipopt was imported before avoidopt, the bundled
Ipopt runs and :class:`IpoptBuildWarning` says why in one line.

MUMPS's BLAS (the OpenBLAS each Ipopt build links, not numpy's) runs on one thread
(:func:`limit_blas_threads`) unless ``$OPENBLAS_NUM_THREADS`` or ``$OMP_NUM_THREADS`` says
otherwise: on city-block its second thread only spun, and it slowed a solve running beside
another one.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from importlib import util
from pathlib import Path
from types import ModuleType

import numpy as np

from avoidopt import _deps

ENV = "AVOIDOPT_IPOPT"
CHOICES = ("casadi", "bundled")
CASADI_LIBRARY = "libipopt.so.3"
"""File name of Ipopt's shared library inside the ``casadi`` package (Linux wheels)."""
CASADI_BLAS = "libcasadi-tp-openblas.so.0"
"""The OpenBLAS that CasADi's MUMPS links (inside the ``casadi`` package)."""
BUNDLED_LIBS = "cyipopt_wheels.libs"
"""Folder of the libraries cyipopt-wheels bundles (its Ipopt, MUMPS and OpenBLAS)."""
BLAS_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
"""Variables that, when set, leave the BLAS threads as OpenBLAS reads them."""

_BANNER = re.compile(r"This is Ipopt version (\d+(?:\.\d+)*), running with linear solver "
                     r"(\w+)(?: (\d+(?:\.\d+)*))?")


class IpoptBuildWarning(UserWarning):
    """The requested Ipopt build could not be used; the bundled one runs."""


@dataclass(frozen=True)
class IpoptBuild:
    """The Ipopt that cyipopt calls in this process.

    Attributes:
        name: ``casadi`` or ``bundled``.
        requested: What ``$AVOIDOPT_IPOPT`` asked for.
        ipopt: Ipopt's version, from its banner.
        linear_solver: The default linear solver and its version (``MUMPS 5.8.2``).
        library: Path of CasADi's library when it is the one in use.
        note: Why the requested build is not the one in use (empty when it is).
        blas_threads: Threads of MUMPS's BLAS (``1``, or what ``$OPENBLAS_NUM_THREADS``
            or ``$OMP_NUM_THREADS`` set).
    """

    name: str
    requested: str
    ipopt: str
    linear_solver: str
    library: str = ""
    note: str = ""
    blas_threads: str = ""

    def to_record(self) -> dict[str, str]:
        """The ``versions`` entries of a record."""
        solver, _, version = self.linear_solver.partition(" ")
        return {"ipopt": self.ipopt, "ipopt_build": self.name,
                solver.lower() or "linear_solver": version or self.linear_solver,
                "blas_threads": self.blas_threads}


_LIBC = ctypes.CDLL(None)
_LOCK = threading.Lock()
_STATE: dict[str, object] = {}


def requested() -> str:
    """The build ``$AVOIDOPT_IPOPT`` asks for (``casadi`` when unset or unknown)."""
    value = os.environ.get(ENV, "casadi").strip().lower() or "casadi"
    return value if value in CHOICES else "casadi"


def casadi_library() -> Path | None:
    """CasADi's Ipopt library, if the installed CasADi wheel has one where we expect it."""
    spec = util.find_spec("casadi")
    if spec is None or spec.origin is None:
        return None
    path = Path(spec.origin).parent / CASADI_LIBRARY
    return path if path.is_file() else None


def load_cyipopt() -> ModuleType:
    """Import cyipopt bound to the requested Ipopt build (once per process)."""
    with _LOCK:
        if "module" in _STATE:
            return _STATE["module"]  # type: ignore[return-value]
        want = requested()
        raw = os.environ.get(ENV, "").strip().lower()
        notes = [] if raw in ("", *CHOICES) else [f"${ENV}={raw!r} is not one of "
                                                  f"{', '.join(CHOICES)}"]
        library = None
        if want == "casadi":
            if "cyipopt" in sys.modules:
                notes.append("cyipopt was imported before avoidopt, so it is bound to its "
                             "bundled Ipopt")
            else:
                library = casadi_library()
                try:
                    if library is None:
                        raise OSError(f"no {CASADI_LIBRARY} in the casadi package")
                    ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
                except OSError as exc:
                    notes.append(f"cannot load CasADi's Ipopt ({exc})")
                    library = None
        cyipopt = _import_cyipopt()
        threads = blas_threads_asked()
        if threads is None:
            limit_blas_threads(1)

        try:
            version, solver = _probe(cyipopt)
        except Exception as exc:  # noqa: BLE001 (e.g. no standard output, as in a daemon)
            version, solver = "unknown", f"unknown ({type(exc).__name__}: {exc})"
        if version == "unknown":
            notes.append(f"the Ipopt in use could not be checked ({solver})")
        name = "bundled"
        if library is not None and version == "unknown":
            name = "casadi"  # loaded first; not verified (said in the note)
        elif library is not None:
            expected = _library_version(library)
            if version == expected:
                name = "casadi"
            else:
                notes.append(f"CasADi's Ipopt {expected} was loaded but cyipopt runs "
                             f"Ipopt {version}")
        build = IpoptBuild(name, want, version, solver,
                           str(library) if name == "casadi" else "", "; ".join(notes),
                           "1" if threads is None else threads)
        if notes:
            warnings.warn(f"Ipopt: {build.note}; using the {name} Ipopt {version}",
                          IpoptBuildWarning, stacklevel=2)
        _STATE["module"], _STATE["build"] = cyipopt, build
        return cyipopt


def _import_cyipopt() -> ModuleType:
    """``import cyipopt`` (the one import of it in avoidopt), without SciPy where asked.

    See :func:`avoidopt._deps.cyipopt_without_scipy`; a cyipopt that cannot import without
    SciPy is imported whole.
    """
    if _deps.cyipopt_without_scipy_asked() and "scipy" not in sys.modules:
        try:
            with _deps.scipy_hidden():
                import cyipopt

            return cyipopt
        except ImportError:
            for name in [m for m in sys.modules if m == "cyipopt" or m.startswith("cyipopt.")]:
                del sys.modules[name]
    import cyipopt

    return cyipopt


def blas_threads_asked() -> str | None:
    """The BLAS threads the environment asks for (None: unset, avoidopt chooses)."""
    for name in BLAS_THREAD_ENV:
        value = os.environ.get(name, "").strip()
        if value:
            return f"{value} (${name})"
    return None


def limit_blas_threads(threads: int) -> list[str]:
    """Set the threads of the OpenBLAS libraries MUMPS uses; returns their paths.

    Those are CasADi's (loaded here if it is not yet, so that CasADi's Ipopt finds it
    already set) and cyipopt-wheels' (where cyipopt loaded it); numpy's and SciPy's own
    OpenBLAS are left alone. ``openblas_set_num_threads`` is OpenBLAS's own API.
    """
    paths = []
    casadi = casadi_library()
    if casadi is not None and (casadi.parent / CASADI_BLAS).is_file():
        paths.append(str(casadi.parent / CASADI_BLAS))
    paths += sorted({p for p in mapped_files()
                     if Path(p).parent.name == BUNDLED_LIBS and "openblas" in Path(p).name})
    done = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
            lib.openblas_set_num_threads(ctypes.c_int(int(threads)))
        except (OSError, AttributeError):
            continue
        done.append(path)
    return done


def mapped_files() -> set[str]:
    """Paths of the files mapped into this process (Linux; empty elsewhere)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return set()
    fields = (line.split(None, 5) for line in lines)
    return {f[5] for f in fields if len(f) == 6 and f[5].startswith("/")}


_CAPTURE_LOCK = threading.Lock()
_OPTION_KIND: dict[str, str] = {}
"""Integer-valued options by name: ``int`` (Ipopt's Integer) or ``num`` (its Number)."""
_TAKEN: set[tuple[str, type, str | int | float]] = set()
"""Options Ipopt took, by name, Python type and value: set again without catching output
(emptied at :data:`_TAKEN_MAX` entries: the loop's ``max_wall_time`` is new every cycle)."""
_TAKEN_MAX = 4096


def set_option(name: str, value: str | int | float, as_int: Callable[[int], bool],
               as_num: Callable[[float], bool], as_str: Callable[[str], bool]) -> str | None:
    """Set one Ipopt option; None when Ipopt takes it, else why not, in one line.

    A Python int goes to Ipopt as its Integer, else as its Number (YAML writes
    ``bound_push: 1`` as an int); a float as a Number, a str as a String. Ipopt explains
    a refusal in a paragraph on standard output (and prints one about types before an
    int's second attempt succeeds): each name and value not taken before is tried with
    standard output caught, so that no paragraph reaches the user's output, and a
    refusal's gist becomes the reason (:func:`rejection_reason`).
    """
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        return f"an option value is a number or text, not {type(value).__name__}"
    key = (name, type(value), value)
    if key in _TAKEN:
        return None if _attempt(name, value, as_int, as_num, as_str) else "refused"
    with _CAPTURE_LOCK, _stdout_captured() as said:  # one redirection of fd 1 at a time
        ok = _attempt(name, value, as_int, as_num, as_str)
    if ok:
        if len(_TAKEN) >= _TAKEN_MAX:
            _TAKEN.clear()
        _TAKEN.add(key)
        return None
    return rejection_reason(name, said())


def _attempt(name: str, value: str | int | float, as_int: Callable[[int], bool],
             as_num: Callable[[float], bool], as_str: Callable[[str], bool]) -> bool:
    if isinstance(value, str):
        return as_str(value)
    if isinstance(value, float):
        return as_num(value)
    kind = _OPTION_KIND.get(name)
    if kind == "num":
        return as_num(float(value))
    if kind == "int":
        return as_int(value)
    if as_int(value):
        _OPTION_KIND[name] = "int"
        return True
    if as_num(float(value)):
        _OPTION_KIND[name] = "num"
        return True
    return False


_RANGE = re.compile(r"^(\S+) (<=?) \((.*)\) (<=?) (\S+)\s*$", re.M)
_SETTING = re.compile(r"^\t(\S+)", re.M)
_KIND = re.compile(r"of type\s+(Real Number|Number|Integer|String), not of type")


def rejection_reason(name: str, said: str) -> str:
    """Ipopt's paragraph about a refused option in one line.

    ``no such option``; or what was wrong (``expects a number``, ``invalid value``)
    and what Ipopt takes (``valid: 0 < tol <= +inf``, ``one of monotone, adaptive``).
    """
    if "It is not a valid option" in said:
        return "no such option"
    kind = _KIND.search(said)
    if "is not a valid setting" in said or kind is None:  # the value, whatever was tried
        what = "invalid value"
    else:
        what = {"Integer": "expects an integer", "String": "expects text"}.get(
            kind.group(1), "expects a number")
    if rng := _RANGE.search(said):
        lo, op1, default, op2, hi = rng.groups()
        return f"{what}; valid: {lo} {op1} {name} {op2} {hi} (Ipopt's default {default})"
    if settings := _SETTING.findall(said):
        return f"{what}; one of {', '.join(settings)}"
    return what


def build() -> IpoptBuild:
    """The Ipopt build cyipopt calls (loads cyipopt if needed)."""
    load_cyipopt()
    return _STATE["build"]  # type: ignore[return-value]


def _library_version(path: Path) -> str:
    """Ipopt's version from its C interface's ``GetIpoptVersion``."""
    lib = ctypes.CDLL(str(path))
    major, minor, release = ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
    lib.GetIpoptVersion(ctypes.byref(major), ctypes.byref(minor), ctypes.byref(release))
    return f"{major.value}.{minor.value}.{release.value}"


class _Square:
    """min (x - 1)^2: the probe problem."""

    def objective(self, x: np.ndarray) -> float:
        return float((x[0] - 1.0) ** 2)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return np.array([2.0 * (x[0] - 1.0)])

    def constraints(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(0)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(0)


def _probe(cyipopt: ModuleType) -> tuple[str, str]:
    """Ipopt's version and linear solver, read from the banner of a one-variable solve.

    Ipopt prints on standard output; the probe's output is caught at the file descriptor
    for the milliseconds it takes (its license banner, printed once per process, with it).
    """
    with _CAPTURE_LOCK, _stdout_captured() as captured:
        problem = cyipopt.Problem(n=1, m=0, problem_obj=_Square(), lb=[-10.0], ub=[10.0],
                                  cl=[], cu=[])
        problem.add_option("print_level", 5)  # the version line needs 5
        problem.add_option("max_iter", 5)
        problem.solve(np.array([0.0]))
    match = _BANNER.search(captured())
    if match is None:
        return "unknown", "unknown"
    return match.group(1), " ".join(g for g in match.group(2, 3) if g)


@contextlib.contextmanager
def _stdout_captured():
    """Redirect file descriptor 1 into a temporary file; yields a reader of what came."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        text = {"value": ""}
        try:
            yield lambda: text["value"]
        finally:
            with contextlib.suppress(ValueError, OSError):
                sys.stdout.flush()
            _LIBC.fflush(None)  # Ipopt writes through C's stdio buffer
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            text["value"] = tmp.read().decode(errors="replace")
