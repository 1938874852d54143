"""Optional C code generation of the compiled NLP, built with the machine's C compiler.

CasADi writes the six functions into one C file; ``gcc -O0`` turns it into a shared
library that CasADi loads with ``external``. On ``hemisphere`` the library evaluates the
Lagrangian Hessian 2.4 times faster than the SX virtual machine (0.55 against 1.35 ms) and
loads in about a millisecond, but the compiler needs some 14 s per problem structure
(30 s at -O1), so it is opt-in (``solver.codegen: true``) and its result is cached beside
the serialized functions. Without a compiler the SX virtual machine is used.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from avoidopt.nlp.cache import FUNCTION_NAMES, LIBRARY
from avoidopt.nlp.compile import CompiledNLP


def compiler() -> str | None:
    """The C compiler to use (``$CC`` or gcc), or None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc"))


def build_library(nlp: CompiledNLP, target: Path) -> Path | None:
    """Generate C for the NLP's functions and compile it to ``target`` (atomically).

    Returns:
        The library path, or None when no compiler is available or compilation fails.
    """
    cc = compiler()
    if cc is None:
        return None
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        gen = ca.CodeGenerator("avoidopt_nlp.c", {"with_header": False})
        for name in FUNCTION_NAMES:
            gen.add(getattr(nlp, name))
        gen.generate(tmp + os.sep)
        out = Path(tmp) / LIBRARY
        proc = subprocess.run([cc, "-O0", "-shared", "-fPIC", str(Path(tmp) / "avoidopt_nlp.c"),
                               "-o", str(out), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            return None
        os.replace(out, target)
    return target


def attach_library(nlp: CompiledNLP, library: Path) -> None:
    """Evaluate the NLP through the compiled library from now on."""
    if nlp.backend == "c":
        return
    for name in FUNCTION_NAMES:
        setattr(nlp, name, ca.external(getattr(nlp, name).name(), str(library)))
    nlp.backend = "c"
