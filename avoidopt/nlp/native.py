"""Ipopt's C interface served directly by the generated library: no Python in an iteration.

Through cyipopt every callback is a Python call, and cyipopt copies the Jacobian's and the
Hessian's values into Ipopt's arrays one Python-indexed element at a time: on ``urban``
about 1 ms per Jacobian and 1.2 ms per Hessian (12,275 and 15,387 values), against 0.08
and 0.19 ms for the generated functions themselves; a quarter of the solve. Here Ipopt's
C interface (``IpStdCInterface``, the one cyipopt itself calls, in the same Ipopt library)
gets five C callbacks from a small glue library (``native.c``), which call the NLP's
generated functions on Ipopt's own arrays. Python sets the problem up, calls
``IpoptSolve`` once (without the GIL) and reads the answer.

``solver.frontend: c`` (or ``$AVOIDOPT_FRONTEND=c``) asks for it; cyipopt stays the
default. It needs the NLP's C library (:mod:`avoidopt.nlp.codegen`) and a C compiler for
the glue (built once, into the cache); where either is missing, or the Ipopt library
cyipopt runs on cannot be found, the solve goes through cyipopt and the result's
``frontend`` says so. Same Ipopt, same options, same functions: the iterates are the
cyipopt path's (a test compares them).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
import tempfile
import threading
from ctypes import c_bool, c_char_p, c_double, c_int, c_longlong, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.nlp import _build, codegen, library
from avoidopt.nlp.compile import CompiledNLP

ENV = "AVOIDOPT_FRONTEND"
FRONTENDS = ("cyipopt", "c")
SOURCE = Path(__file__).with_name("native.c")
"""The glue's C source."""
FUNCTIONS = ("f", "grad_f", "g", "jac_g", "hess_l")
"""The generated library's symbols, in the glue's order (:data:`avoidopt.nlp.codegen.COMPILED`)."""

_P5 = c_void_p * 5


class _Native(ctypes.Structure):
    """``avoidopt_native`` of ``native.c``: what the callbacks need, and their counters."""

    _fields_ = [("fn", _P5), ("arg", _P5), ("res", _P5), ("iw", _P5), ("w", _P5),
                ("jac_rows", c_void_p), ("jac_cols", c_void_p), ("hess_rows", c_void_p),
                ("hess_cols", c_void_p), ("nnz_jac", c_int), ("nnz_hess", c_int),
                ("sigma", c_double), ("calls", c_longlong * 5), ("eval_s", c_double),
                ("iterations", c_int), ("stop", c_void_p)]


def requested(setting: str | None = None) -> str:
    """The front end asked for: ``setting``, else ``$AVOIDOPT_FRONTEND``, else ``cyipopt``."""
    value = (setting or os.environ.get(ENV, "") or "cyipopt").strip().lower()
    return value if value in FRONTENDS else "cyipopt"


_LOCK = threading.Lock()
_CACHE: dict[str, Any] = {}


def _glue() -> ctypes.CDLL | None:
    """The glue library, built with the machine's C compiler once (None without one)."""
    with _LOCK:
        if "glue" in _CACHE:
            return _CACHE["glue"]
        _CACHE["glue"] = lib = _build_glue()
        return lib


def _build_glue() -> ctypes.CDLL | None:
    from avoidopt.nlp.cache import default_cache_dir

    cc = codegen.compiler()
    if cc is None:
        return None
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]
    base = default_cache_dir()
    folder = (base.parent / "native" / digest) if base is not None else Path(
        tempfile.mkdtemp(prefix="avoidopt-native-"))
    target = folder / "native.so"
    if not target.is_file():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                out = Path(tmp) / "native.so"
                if _build.compile_library(cc, SOURCE, out) is not None:
                    return None
                os.replace(out, target)  # whole or not at all
        except OSError:
            return None
    lib = ctypes.CDLL(str(target))
    lib.avoidopt_native_size.restype = ctypes.c_size_t
    if lib.avoidopt_native_size() != ctypes.sizeof(_Native):
        return None  # the struct above and native.c disagree: never call into it
    return lib


def _ipopt_path() -> Path | None:
    """The Ipopt library cyipopt calls (CasADi's, or the one cyipopt-wheels bundles)."""
    build = library.build()
    if build.name == "casadi" and build.library:
        return Path(build.library)
    casadi = library.casadi_library()
    for path in sorted(library.mapped_files()):
        if "libipopt" in Path(path).name and (casadi is None or Path(path) != casadi):
            return Path(path)
    return None


def _ipopt() -> ctypes.CDLL | None:
    """Ipopt's C interface, with the argument types of IpStdCInterface.h (Ipopt 3.14)."""
    with _LOCK:
        if "ipopt" in _CACHE:
            return _CACHE["ipopt"]
        path = _ipopt_path()
        lib = None
        if path is not None:
            lib = ctypes.CDLL(str(path))
            lib.CreateIpoptProblem.restype = c_void_p
            lib.CreateIpoptProblem.argtypes = [c_int, c_void_p, c_void_p, c_int, c_void_p,
                                               c_void_p, c_int, c_int, c_int, *[c_void_p] * 5]
            lib.FreeIpoptProblem.argtypes = [c_void_p]
            lib.FreeIpoptProblem.restype = None
            lib.AddIpoptStrOption.argtypes = [c_void_p, c_char_p, c_char_p]
            lib.AddIpoptNumOption.argtypes = [c_void_p, c_char_p, c_double]
            lib.AddIpoptIntOption.argtypes = [c_void_p, c_char_p, c_int]
            for name in ("AddIpoptStrOption", "AddIpoptNumOption", "AddIpoptIntOption",
                         "SetIpoptProblemScaling", "SetIntermediateCallback"):
                getattr(lib, name).restype = c_bool
            lib.SetIpoptProblemScaling.argtypes = [c_void_p, c_double, c_void_p, c_void_p]
            lib.SetIntermediateCallback.argtypes = [c_void_p, c_void_p]
            lib.IpoptSolve.argtypes = [c_void_p, *[c_void_p] * 6, c_void_p]
            lib.IpoptSolve.restype = c_int
        _CACHE["ipopt"] = lib
        return lib


@dataclass
class _Function:
    """One generated function: its address and work sizes."""

    address: int
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


def _functions(path: str) -> list[_Function]:
    """The generated library's five functions (loaded once per library)."""
    with _LOCK:
        key = "lib:" + path
        if key not in _CACHE:
            lib = ctypes.CDLL(path)
            out = []
            for name in FUNCTIONS:
                sizes = [c_longlong() for _ in range(4)]
                work = getattr(lib, name + "_work")
                work.argtypes = [ctypes.POINTER(c_longlong)] * 4
                if work(*sizes) != 0:
                    raise RuntimeError(f"{path}: {name}_work failed")
                out.append(_Function(ctypes.cast(getattr(lib, name), c_void_p).value,
                                     *(int(s.value) for s in sizes)))
            _CACHE[key] = (lib, out)  # keep the library loaded
        return _CACHE[key][1]


def unavailable(nlp: CompiledNLP) -> str:
    """Why the C front end cannot solve ``nlp`` (empty when it can)."""
    if nlp.backend != "c" or not nlp.library:
        return "the NLP has no C library yet"
    if _glue() is None:
        return "no C compiler for the glue library"
    if _ipopt() is None:
        return "the Ipopt library cyipopt uses was not found"
    return ""


@dataclass
class NativeAnswer:
    """What ``IpoptSolve`` returned, and the glue's counters."""

    status: int
    x: np.ndarray
    objective: float
    mult_g: np.ndarray
    mult_x_L: np.ndarray
    mult_x_U: np.ndarray
    iterations: int
    eval_s: float
    calls: dict[str, int]
    rejected: dict[str, str]


def solve(nlp: CompiledNLP, p: np.ndarray, x0: np.ndarray, bounds: tuple[np.ndarray, ...],
          options: dict[str, str | int | float], scaling: bool,
          warm: dict[str, np.ndarray], stop: np.ndarray | None = None) -> NativeAnswer:
    """One ``IpoptSolve`` of ``nlp`` at parameters ``p`` through the glue.

    ``bounds``: (lbx, ubx, lbg, ubg), already clipped to Ipopt's infinity; ``scaling``:
    pass the NLP's user scaling; ``warm``: initial ``mult_g``, ``mult_x_L``, ``mult_x_U``;
    ``stop``: a C ``int`` array whose first entry, once nonzero, ends the solve at the next
    iteration (Ipopt's user stop), read by the glue's intermediate callback.
    Options Ipopt rejects are returned in ``rejected`` (nothing solved then).
    """
    glue, ipopt = _glue(), _ipopt()
    assert glue is not None and ipopt is not None and nlp.library
    sizes = {"x0": (x0, nlp.n), "lbx": (bounds[0], nlp.n), "ubx": (bounds[1], nlp.n),
             "lbg": (bounds[2], nlp.m), "ubg": (bounds[3], nlp.m), "p": (p, len(nlp.params)),
             **{k: (v, nlp.m if k == "mult_g" else nlp.n) for k, v in warm.items()}}
    for name, (array, size) in sizes.items():  # Ipopt reads exactly that many numbers
        if np.shape(array) != (size,):
            raise ValueError(f"{name} has shape {np.shape(array)}, the NLP needs ({size},)")
    fns = _functions(nlp.library)
    keep: list[np.ndarray] = []  # every buffer the C side points into, alive to the end

    def ptr(a: np.ndarray) -> int:
        keep.append(a)
        return a.ctypes.data

    p = np.ascontiguousarray(p, dtype=float)
    d = _Native()
    for k, fn in enumerate(fns):
        args = np.zeros(max(fn.sz_arg, 4), dtype=np.uintp)
        args[1] = p.ctypes.data  # x (0), sigma (2) and lambda (3) are set by the callback
        d.fn[k] = fn.address
        d.arg[k] = ptr(args)
        d.res[k] = ptr(np.zeros(max(fn.sz_res, 1), dtype=np.uintp))
        d.iw[k] = ptr(np.zeros(max(fn.sz_iw, 1), dtype=np.int64))
        d.w[k] = ptr(np.zeros(max(fn.sz_w, 1), dtype=float))
    keep.append(p)
    d.jac_rows = ptr(np.ascontiguousarray(nlp.jac_rows, dtype=np.int32))
    d.jac_cols = ptr(np.ascontiguousarray(nlp.jac_cols, dtype=np.int32))
    d.hess_rows = ptr(np.ascontiguousarray(nlp.hess_rows, dtype=np.int32))
    d.hess_cols = ptr(np.ascontiguousarray(nlp.hess_cols, dtype=np.int32))
    d.nnz_jac, d.nnz_hess = len(nlp.jac_rows), len(nlp.hess_rows)
    if stop is not None:
        if stop.dtype != np.intc or not stop.flags.c_contiguous:
            raise ValueError("stop must be a contiguous array of C int")
        d.stop = ptr(stop)

    lbx, ubx, lbg, ubg = (np.ascontiguousarray(b, dtype=float) for b in bounds)
    callbacks = [ctypes.cast(getattr(glue, "avoidopt_" + name), c_void_p).value
                 for name in ("eval_f", "eval_g", "eval_grad_f", "eval_jac_g", "eval_h")]
    problem = ipopt.CreateIpoptProblem(nlp.n, ptr(lbx), ptr(ubx), nlp.m, ptr(lbg), ptr(ubg),
                                       d.nnz_jac, d.nnz_hess, 0, *callbacks)
    if not problem:
        raise RuntimeError("Ipopt's CreateIpoptProblem failed")
    try:
        said = {name: _add_option(ipopt, problem, name, value)
                for name, value in options.items()}
        rejected = {name: why for name, why in said.items() if why is not None}
        if rejected:
            return NativeAnswer(-12, x0, np.nan, np.zeros(nlp.m), np.zeros(nlp.n),
                                np.zeros(nlp.n), 0, 0.0, {}, rejected)
        if scaling:
            xs = np.ascontiguousarray(nlp.x_scaling, dtype=float)
            gs = np.ascontiguousarray(nlp.g_scaling, dtype=float)
            ipopt.SetIpoptProblemScaling(problem, float(nlp.obj_scaling), ptr(xs), ptr(gs))
        ipopt.SetIntermediateCallback(
            problem, ctypes.cast(glue.avoidopt_intermediate, c_void_p).value)
        x = np.array(x0, dtype=float)
        g = np.zeros(nlp.m)
        obj = np.zeros(1)
        mults = [np.array(warm[k], dtype=float) if k in warm else np.zeros(size)
                 for k, size in (("mult_g", nlp.m), ("mult_x_L", nlp.n), ("mult_x_U", nlp.n))]
        status = ipopt.IpoptSolve(problem, ptr(x), ptr(g), ptr(obj), *map(ptr, mults),
                                  ctypes.addressof(d))
    finally:
        ipopt.FreeIpoptProblem(problem)
    calls = dict(zip(("f", "grad", "g", "jac", "hess"), (int(c) for c in d.calls),
                     strict=True))
    return NativeAnswer(int(status), x, float(obj[0]), *mults, int(d.iterations),
                        float(d.eval_s), calls, {})


def _add_option(ipopt: ctypes.CDLL, problem: int, name: str,
                value: str | int | float) -> str | None:
    """Set one Ipopt option by its Python type, as cyipopt's ``add_option`` does.

    None when Ipopt takes it, else why not (:func:`avoidopt.nlp.library.set_option`).
    """
    key = name.encode()
    return library.set_option(
        name, value, lambda v: bool(ipopt.AddIpoptIntOption(problem, key, v)),
        lambda v: bool(ipopt.AddIpoptNumOption(problem, key, v)),
        lambda v: bool(ipopt.AddIpoptStrOption(problem, key, v.encode())))


def status_message(status: int) -> str:
    """The message cyipopt gives for an Ipopt return code (the same on both front ends)."""
    cyipopt = library.load_cyipopt()
    messages = getattr(sys.modules.get(cyipopt.Problem.__module__), "STATUS_MESSAGES", {})
    message = messages.get(status, f"Ipopt returned status {status}")
    return message.decode() if isinstance(message, bytes) else str(message)
