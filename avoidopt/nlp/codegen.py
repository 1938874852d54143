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
import fcntl
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

from avoidopt.nlp import _build
from avoidopt.nlp.compile import CompiledNLP

COMPILED = {"fn_f": "f", "fn_grad": "grad_f", "fn_g": "g", "fn_jac": "jac_g",
            "fn_hess": "hess_l"}
"""The functions in the C library and their CasADi names (the library's symbols)."""
LIBRARY = "nlp.so"
"""File name of the generated C library inside a cache entry."""

MARKER = ".building"
"""The build marker in a cache entry: the builder holds an exclusive lock on it
(``flock``) for as long as it lives, gcc included, and writes its host and pid in it."""
NOT_BUILT = _build.NOT_BUILT
"""Left in a cache entry whose background build failed, ran past
:data:`~avoidopt.nlp._build.BUILD_TIMEOUT_S` or out of
:data:`~avoidopt.nlp._build.BUILD_MEMORY_BYTES`: why, in a line. That entry is not built
in the background again (a new avoidopt or CasADi is a new entry)."""
LEFTOVERS = (".build-*", "tmp*")
"""Folders a build leaves in a cache entry while it runs (the background builder's, and
:func:`build_library`'s): a dead builder's are removed by the next one."""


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

    Under the entry's build lock: while another process builds it, None at once.

    Returns:
        The library path, or None when no compiler is available, the build fails or
        another process is building it.
    """
    cc = compiler()
    if cc is None:
        return None
    target.parent.mkdir(parents=True, exist_ok=True)
    fd = claim(target.parent)
    if fd is None:
        return None
    try:
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            src = _source(nlp, Path(tmp))
            out = Path(tmp) / LIBRARY
            if _build.compile_library(cc, src, out, fd) is not None:
                return None
            _build.place(out, target)
        return target
    finally:
        (target.parent / MARKER).unlink(missing_ok=True)
        os.close(fd)


def claim(entry: Path) -> int | None:
    """Take ``entry``'s build lock: a descriptor of its marker, locked, or None if held.

    The lock (``flock``) is the process's as long as the descriptor is open in it or in a
    child it is passed to; the system drops it when they end, however they end, so a dead
    builder never holds a library up. The marker is written with this host and pid, and
    a dead builder's leftover folders (:data:`LEFTOVERS`) are removed.
    """
    marker = entry / MARKER
    while True:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError:  # the entry is gone or read-only
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if os.fstat(fd).st_ino == os.stat(marker).st_ino:
                break  # the marker is still this file: ours
        except OSError:  # a live builder holds it (or the marker went meanwhile)
            os.close(fd)
            if marker.exists():
                return None
            continue
        os.close(fd)  # removed and made anew between the open and the lock: again
    os.ftruncate(fd, 0)
    os.write(fd, f"{socket.gethostname()} {os.getpid()}\n".encode())
    for pattern in LEFTOVERS:
        for old in entry.glob(pattern):
            if old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    return fd


def building(entry: Path) -> bool:
    """Whether a live process is building ``entry``'s library (holds its marker's lock)."""
    try:
        fd = os.open(entry / MARKER, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # and with it the shared lock just taken
    return False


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

    Returns False when there is no compiler, the library is there, an earlier build of
    it failed (:data:`NOT_BUILT`), or another live process is building it. The builder
    inherits the build lock (:func:`claim`): one builder per library, and none held up by
    a builder that died.
    """
    cc = compiler()
    if (cc is None or ((entry / LIBRARY).is_file() and library_intact(entry / LIBRARY))
            or (entry / NOT_BUILT).exists()):
        return False
    fd = claim(entry)
    if fd is None:
        return False
    marker = entry / MARKER
    try:
        if (entry / LIBRARY).is_file() and library_intact(entry / LIBRARY):
            raise FileExistsError  # built while the lock was being taken
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry))
        src = _source(nlp, tmp)
        subprocess.Popen([sys.executable, _build.__file__, cc, str(src), str(entry / LIBRARY),
                          str(marker), str(fd)], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True, cwd=tmp, pass_fds=(fd,))
    except OSError:
        marker.unlink(missing_ok=True)
        return False
    finally:
        os.close(fd)  # the builder holds the lock now (or nobody does)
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
