"""On-disk cache of compiled NLPs, keyed by a structure hash chosen by the caller.

A cache entry is a folder holding the six CasADi functions (``Function.save``), the
sparsity patterns and the names of the Pyomo variables, parameters and constraints in NLP
order. Loading it skips the Pyomo walk and the symbolic differentiation; the names tie the
functions back to the freshly built Pyomo model, and any mismatch means a miss.

The folder is ``$AVOIDOPT_CACHE_DIR`` (``off`` disables the cache), else
``$XDG_CACHE_HOME/avoidopt/nlp``, else ``~/.cache/avoidopt/nlp``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from avoidopt.nlp.compile import CompiledNLP

FUNCTION_NAMES = {"fn_f": "f", "fn_grad": "grad_f", "fn_g": "g", "fn_jac": "jac_g",
                  "fn_hess": "hess_l", "fn_bounds": "bounds"}
"""CasADi names of the compiled functions (also their symbols in the C library)."""
LIBRARY = "nlp.so"
"""File name of the generated C library inside an entry."""
_FORMAT = 1
MAX_ENTRIES = 16
"""Entries kept; the least recently used go first (an entry is 5-30 MB)."""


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
        for name in FUNCTION_NAMES:
            getattr(nlp, name).save(str(tmp / f"{name}.casadi"))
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


def _prune(folder: Path) -> None:
    entries = [e for e in folder.iterdir() if e.is_dir() and not e.name.startswith(".")]
    entries.sort(key=lambda e: e.stat().st_mtime, reverse=True)
    for old in entries[MAX_ENTRIES:]:
        shutil.rmtree(old, ignore_errors=True)


def load(model: pyo.ConcreteModel, key: str, folder: Path,
         lazy: bool = False) -> CompiledNLP | None:
    """The cached NLP for ``model``, or None on a miss (absent, stale or unreadable).

    With ``lazy`` and a compiled library in the entry, the functions come from the library
    and the serialized SX functions are read only if their expressions are asked for.
    """
    entry = folder / key
    if not (entry / "meta.json").is_file():
        return None
    t0 = time.perf_counter()
    try:
        meta = json.loads((entry / "meta.json").read_text())
        if meta.get("format") != _FORMAT or meta.get("casadi") != ca.__version__:
            return None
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
        if lazy and library.is_file():
            fns = {name: ca.external(FUNCTION_NAMES[name], str(library)) for name in FUNCTION_NAMES}
        else:
            fns = {name: ca.Function.load(str(entry / f"{name}.casadi")) for name in FUNCTION_NAMES}
        sp = np.load(entry / "sparsity.npz")
    except (KeyError, OSError, ValueError, RuntimeError):
        return None
    if objective is None or not all(v.parent_component() is not None for v in variables):
        return None
    nlp = CompiledNLP(variables=variables, constraints=constraints, params=params,
                      objective=objective, sense=float(meta["sense"]), **fns,
                      jac_rows=sp["jac_rows"], jac_cols=sp["jac_cols"],
                      hess_rows=sp["hess_rows"], hess_cols=sp["hess_cols"], compile_s=0.0)
    nlp.read_scaling(model)
    nlp.cache_entry = entry
    if lazy and library.is_file():
        nlp.backend = "c"
    nlp.compile_s = time.perf_counter() - t0
    nlp.cached = True
    os.utime(entry)  # mark as recently used
    return nlp
