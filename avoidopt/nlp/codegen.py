"""C code generation of the compiled NLP, built with the machine's C compiler.

CasADi writes the five derivative functions into one C file; the templates
(:mod:`avoidopt.nlp.template`) appear once each, inside loops over their instances, so the
file stays small (about 0.5 MB for ``hemisphere``) and ``gcc -O1`` builds it in a few
seconds. CasADi loads the library with ``external``. It evaluates the derivatives about ten
times faster than CasADi's virtual machine (``avoidopt bench`` shows both backends) and
returns the same iterates bit for bit (``-ffp-contract=off`` keeps gcc from fusing
multiply-adds). The bounds, which
depend on parameters only and are evaluated once per solve, stay in the virtual machine.

``solver.codegen``: ``auto`` (the default) builds the library in a detached process after
a cold compile and switches to it once it is there (this and later processes); ``true``
builds it at once; ``false`` never. When a scenario does not say, ``$AVOIDOPT_CODEGEN``
(``auto``, ``on``, ``off``) decides. Without a compiler, or with the cache off for
``auto``, the virtual machine is used.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

from avoidopt.nlp import _build
from avoidopt.nlp.compile import CompiledNLP

COMPILED = {"fn_f": "f", "fn_grad": "grad_f", "fn_g": "g", "fn_jac": "jac_g",
            "fn_hess": "hess_l"}
"""The functions in the C library and their CasADi names (the library's symbols)."""
LIBRARY = "nlp.so"
"""File name of the generated C library inside a cache entry."""

STALE_BUILD_S = 600.0
"""A build marker older than this (s) belongs to a builder that died; it is ignored."""


def mode(setting: bool | str | None) -> str:
    """``on``, ``auto`` or ``off`` for a scenario's ``solver.codegen``.

    An unset value (None) takes ``$AVOIDOPT_CODEGEN`` (``on``, ``auto`` or ``off``), else
    ``auto``.
    """
    if setting is True:
        return "on"
    if setting is False:
        return "off"
    if setting is None:
        env = os.environ.get("AVOIDOPT_CODEGEN", "").strip().lower()
        if env in ("on", "auto", "off"):
            return env
    return "auto"


def compiler() -> str | None:
    """The C compiler to use (``$CC`` or gcc), or None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc"))


def _source(nlp: CompiledNLP, folder: Path) -> Path:
    gen = ca.CodeGenerator("avoidopt_nlp.c", {"with_header": False})
    for name in COMPILED:
        gen.add(getattr(nlp, name))
    gen.generate(str(folder) + os.sep)
    return folder / "avoidopt_nlp.c"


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
        src = _source(nlp, Path(tmp))
        out = Path(tmp) / LIBRARY
        if not _build.compile_library(cc, src, out):
            return None
        _build.place(out, target)
    return target


def library_intact(library: Path) -> bool:
    """Whether ``library`` is whole: its bytes match the digest written when it was built.

    Loading a truncated shared library can end the process with SIGBUS, no message; a
    damaged one is removed (with its digest) so that it is built again.
    """
    sidecar = Path(str(library) + _build.DIGEST)
    try:
        ok = sidecar.read_text().strip() == _build.digest(library)
    except OSError:
        ok = False
    if not ok:
        for f in (library, sidecar):
            with contextlib.suppress(OSError):
                f.unlink()
    return ok


def start_build(nlp: CompiledNLP, entry: Path) -> bool:
    """Start building ``entry``'s library in a detached process.

    Returns False when there is no compiler or another process is already building it.
    """
    cc = compiler()
    if cc is None or ((entry / LIBRARY).is_file() and library_intact(entry / LIBRARY)):
        return False
    marker = entry / ".building"
    try:
        if marker.exists() and time.time() - marker.stat().st_mtime > STALE_BUILD_S:
            marker.unlink(missing_ok=True)
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:  # being built, or the entry is gone or read-only
        return False
    os.close(fd)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry))
        src = _source(nlp, tmp)
        subprocess.Popen([sys.executable, _build.__file__, cc, str(src), str(entry / LIBRARY),
                          str(marker)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, cwd=tmp)
    except OSError:
        marker.unlink(missing_ok=True)
        return False
    return True


def attach_library(nlp: CompiledNLP, library: Path) -> bool:
    """Evaluate the NLP through the compiled library from now on, if it is there and intact.

    Returns whether the NLP evaluates through a library now (a damaged one is removed).
    """
    if nlp.backend == "c":
        return True
    if not library.is_file() or not library_intact(library):
        return False
    for name in COMPILED:
        setattr(nlp, name, ca.external(getattr(nlp, name).name(), str(library)))
    nlp.backend, nlp.library = "c", str(library)
    return True
