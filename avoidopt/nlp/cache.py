"""On-disk cache of compiled NLPs, keyed by a hash of what shapes the NLP, and its policy.

A cache entry is a folder holding the recorded expression tape (flat numpy arrays, some
hundred kB), the derivative sparsity patterns and the names of the Pyomo variables,
parameters and constraints in NLP order; with code generation also the C library
(:mod:`avoidopt.nlp.codegen`). Loading
it skips the Pyomo walk; the names tie the tape back to the freshly built Pyomo model, and
any mismatch means a miss. The SX and its derivatives are rebuilt from the tape: that is
as fast as reading CasADi's serialized functions (0.29 s for ``hemisphere``) and writing
the tape costs milliseconds instead of 0.33 s, so a cold compile does not pay for the
cache.

The folder is ``$AVOIDOPT_CACHE_DIR`` (``off`` disables the cache), else
``$XDG_CACHE_HOME/avoidopt/nlp``, else ``~/.cache/avoidopt/nlp``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
import time
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from avoidopt.nlp import codegen
from avoidopt.nlp.codegen import COMPILED, LIBRARY
from avoidopt.nlp.compile import CompiledNLP, bounds_function, compile_model, from_tape
from avoidopt.nlp.tape import Tape

_FORMAT = 2
MAX_ENTRIES = 32
"""Entries kept; the least recently used go first (an entry is about 0.5-2 MB)."""


def default_cache_dir() -> Path | None:
    """The cache folder, or None when caching is switched off."""
    env = os.environ.get("AVOIDOPT_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "0", "off", "none", "false") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "avoidopt" / "nlp"


def store(nlp: CompiledNLP, key: str, folder: Path) -> None:
    """Write a cache entry atomically (a temporary folder renamed into place)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / key
    if target.exists():
        return
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=folder))
    try:
        np.savez(tmp / "tape.npz", **nlp.tape.arrays())
        np.savez(tmp / "sparsity.npz", jac_rows=nlp.jac_rows, jac_cols=nlp.jac_cols,
                 hess_rows=nlp.hess_rows, hess_cols=nlp.hess_cols)
        meta = {"format": _FORMAT, "casadi": ca.__version__, "sense": nlp.sense,
                "objective": nlp.objective.name,
                "variables": [v.name for v in nlp.variables],
                "params": [p.name for p in nlp.params],
                "constraints": [c.name for c in nlp.constraints]}
        (tmp / "meta.json").write_text(json.dumps(meta))
        try:
            os.replace(tmp, target)
        except OSError:  # another process stored it first
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _prune(folder)


_KEY = re.compile(r"^[0-9a-f]{32}$")


def is_entry(path: Path) -> bool:
    """Whether ``path`` is one of the cache's own entries: a key-named folder with its files.

    Nothing else in the cache folder is ever touched (it may be a shared folder).
    """
    return (_KEY.match(path.name) is not None and path.is_dir()
            and (path / "meta.json").is_file() and (path / "tape.npz").is_file())


def _prune(folder: Path) -> None:
    entries = [e for e in folder.iterdir() if is_entry(e)]
    entries.sort(key=lambda e: e.stat().st_mtime, reverse=True)
    for old in entries[MAX_ENTRIES:]:
        shutil.rmtree(old, ignore_errors=True)


def _discard(entry: Path, why: str = "") -> None:
    """Remove an unreadable entry (one line on stderr), so that the next store replaces it.

    Entries are renamed into place whole, so an unreadable one is damaged, not half-written.
    """
    if why:
        warnings.warn(f"NLP cache: entry {entry} is damaged ({why}); compiling anew",
                      stacklevel=3)
    if is_entry(entry) or (entry / "meta.json").is_file():
        shutil.rmtree(entry, ignore_errors=True)


def load(model: pyo.ConcreteModel, key: str, folder: Path,
         lazy: bool = False) -> CompiledNLP | None:
    """The cached NLP for ``model``, or None on a miss (absent, stale or unreadable).

    With ``lazy`` and a compiled library in the entry, the functions come from the library
    and the SX is rebuilt from the tape only if its expressions are asked for.
    """
    entry = folder / key
    if not (entry / "meta.json").is_file():
        return None
    t0 = time.perf_counter()
    try:
        meta = json.loads((entry / "meta.json").read_text())
        if not isinstance(meta, dict):
            return _discard(entry, "meta.json is not an object")
        if meta.get("format") != _FORMAT or meta.get("casadi") != ca.__version__:
            return _discard(entry)
        var_by_name = {v.name: v for v in model.component_data_objects(pyo.Var)}
        par_by_name = {p.name: p for p in model.component_data_objects(pyo.Param)}
        con_by_name = {c.name: c for c in model.component_data_objects(pyo.Constraint,
                                                                       active=True)}
        if len(con_by_name) != len(meta["constraints"]):
            return None
        variables = [var_by_name[n] for n in meta["variables"]]
        params = [par_by_name[n] if n in par_by_name else var_by_name[n] for n in meta["params"]]
        constraints = [con_by_name[n] for n in meta["constraints"]]
        objective = model.find_component(meta["objective"])
        library = entry / LIBRARY
        with np.load(entry / "tape.npz") as z:
            tape = Tape.from_arrays({k: z[k] for k in z.files})
        with np.load(entry / "sparsity.npz") as z:
            sp = {k: z[k] for k in z.files}
        if objective is None or not all(v.parent_component() is not None for v in variables):
            return None
        sense = float(meta["sense"])
        if lazy and library.is_file() and codegen.library_intact(library):
            fns = {name: ca.external(COMPILED[name], str(library)) for name in COMPILED}
            nlp = CompiledNLP(variables=variables, constraints=constraints, params=params,
                              objective=objective, sense=sense, **fns,
                              fn_bounds=bounds_function(tape, len(constraints)),
                              compile_s=0.0, tape=tape, backend="c", library=str(library),
                              **sp)
        else:
            nlp = from_tape(tape, variables, params, constraints, objective, sense)
    except Exception as exc:  # noqa: BLE001 -- any damage (BadZipFile, EOFError, TypeError...)
        return _discard(entry, f"{type(exc).__name__}: {exc}")
    if not all(np.array_equal(getattr(nlp, k), v) for k, v in sp.items()):
        return _discard(entry)  # a tape that no longer gives the stored derivative structure
    nlp.read_scaling(model)
    nlp.compile_s = time.perf_counter() - t0
    nlp.cached = True
    with contextlib.suppress(OSError):  # a read-only cache is used read-only
        os.utime(entry)  # mark as recently used
    return nlp


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of avoidopt's own source: a new version never reads an old version's entries."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def structure_key(structure: dict[str, Any]) -> str:
    """Cache key of an NLP: its structure (plain JSON data), avoidopt's code and CasADi's version.

    ``structure`` is what the caller's model builder turns into expressions (for the
    avoidance problem :meth:`avoidopt.ocp.data.OCPData.structure`); values that reach the
    NLP as parameters or bounds stay out of it, so scenes that differ only in those share
    an entry.
    """
    blob = json.dumps({"structure": structure, "code": code_fingerprint(),
                       "casadi": ca.__version__}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _usable(folder: Path | None, key: str) -> Path | None:
    """``folder``, or None (with a warning) when its entries cannot even be looked at.

    A cache problem costs speed, not correctness: a name too long for the file system,
    a path through a file, no permission to look.
    """
    if folder is None:
        return None
    try:
        os.stat(folder / key / "meta.json")
    except (FileNotFoundError, NotADirectoryError):
        pass  # a miss, or a folder still to be made
    except OSError as exc:
        warnings.warn(f"NLP cache: {folder} cannot be used ({exc.strerror}); compiling "
                      "without it (set AVOIDOPT_CACHE_DIR to a usable folder, or off)",
                      stacklevel=3)
        return None
    return folder


def compile_cached(model: pyo.ConcreteModel, key: str,
                   codegen_setting: bool | str | None = None) -> tuple[CompiledNLP, Path | None]:
    """Load the compiled NLP from the on-disk cache, or compile and store it.

    ``codegen_setting`` is ``solver.codegen`` (see :mod:`avoidopt.nlp.codegen`): with
    ``auto`` a cached C library is used at once, and after a cold compile one is built in
    the background; with ``True`` it is built now if missing.

    Returns:
        The NLP, and the library being built in the background (None if none is).
    """
    how = codegen.mode(codegen_setting)
    folder = _usable(default_cache_dir(), key)
    nlp = None
    if folder is not None:
        nlp = load(model, key, folder, lazy=how != "off")
    if nlp is None:
        nlp = compile_model(model)
        if folder is not None:
            # a read-only or full cache folder costs speed, not correctness
            with contextlib.suppress(OSError):
                store(nlp, key, folder)
    nlp.key = key
    entry = folder / key if folder is not None and (folder / key).is_dir() else None
    if how == "on" and nlp.backend != "c":
        library = entry / LIBRARY if entry is not None else None
        if library is None or not codegen.attach_library(nlp, library):
            with contextlib.suppress(OSError):
                library = codegen.build_library(
                    nlp, library or Path(tempfile.mkdtemp(prefix="avoidopt-")) / LIBRARY)
            if library is not None:
                codegen.attach_library(nlp, library)
    elif how == "auto" and nlp.backend != "c" and entry is not None:
        library = entry / LIBRARY
        if not codegen.attach_library(nlp, library) and (
                codegen.start_build(nlp, entry) or codegen.building(entry)):
            return nlp, library  # being built, here or by another process
    return nlp, None
