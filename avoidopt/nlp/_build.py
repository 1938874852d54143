"""Build a generated C file into the cache entry's library, detached from the caller.

Run as ``python _build.py CC SOURCE TARGET MARKER LOCK_FD`` by
:func:`avoidopt.nlp.codegen.start_build`, holding the build lock on descriptor ``LOCK_FD``
(passed on to gcc). It imports nothing from avoidopt, so it starts at once; the library is
renamed into place whole, and the source folder and the marker are removed whatever
happens. A build that fails or runs out of time or memory leaves :data:`NOT_BUILT`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

DIGEST = ".sha256"
"""Suffix of the library's digest file, written before the library is renamed into place."""


def digest(path: Path) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def place(out: Path, target: Path) -> None:
    """Rename the built library ``out`` onto ``target``, its digest first (both atomic).

    A library without its digest, or whose bytes do not match it (truncated, damaged), is
    never loaded (:func:`avoidopt.nlp.codegen.library_intact`).
    """
    sidecar = Path(str(target) + DIGEST)
    tmp = Path(str(out) + DIGEST)
    tmp.write_text(digest(out))
    os.replace(tmp, sidecar)
    os.replace(out, target)


_LIMITED = ("import os, resource, sys; resource.setrlimit(resource.RLIMIT_AS, "
            "(int(sys.argv[1]),) * 2); os.execvp(sys.argv[2], sys.argv[2:])")
"""Runs a command with a ceiling on its address space (no ``preexec_fn``: a threaded
caller may fork safely)."""


def compile_library(cc: str, source: Path, out: Path, lock_fd: int | None = None
                    ) -> str | None:
    """Compile ``source`` into the shared library ``out``: None if it worked, else why.

    gcc inherits the build lock ``lock_fd`` (so the lock lasts as long as gcc does), and
    runs at most :data:`BUILD_TIMEOUT_S` in at most :data:`BUILD_MEMORY_BYTES`.
    """
    proc = subprocess.Popen([sys.executable, "-c", _LIMITED, str(BUILD_MEMORY_BYTES), cc,
                             *FLAGS, str(source), "-o", str(out), "-lm"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            pass_fds=() if lock_fd is None else (lock_fd,),
                            start_new_session=True)  # its own group: cc1 and as go with it
    try:
        _, err = proc.communicate(timeout=BUILD_TIMEOUT_S)
    except BaseException as exc:  # past the time, or interrupted: the whole group goes
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if isinstance(exc, subprocess.TimeoutExpired):
            return f"gcc ran past {BUILD_TIMEOUT_S:.0f} s"
        raise
    if proc.returncode < 0:  # killed from outside: no verdict on the source, try again
        raise OSError(f"gcc ended by signal {-proc.returncode}")
    if proc.returncode != 0:
        tail = (err.strip().splitlines() or [f"exit {proc.returncode}"])[-1]
        return f"gcc failed: {tail[:200]}"
    return None


def main(cc: str, source: str, target: str, marker: str, lock_fd: str = "") -> int:
    src = Path(source)
    out = src.with_suffix(".so")
    fd = int(lock_fd) if lock_fd else None
    try:
        if fd is not None:  # the marker names the builder now
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{socket.gethostname()} {os.getpid()}\n".encode(), 0)
        why = compile_library(cc, src, out, fd)
        if why is not None:  # not tried again for this entry: it would fail again
            Path(target).with_name(NOT_BUILT).write_text(why + "\n")
            return 1
        place(out, Path(target))
        return 0
    except OSError:
        return 1
    finally:
        shutil.rmtree(src.parent, ignore_errors=True)
        Path(marker).unlink(missing_ok=True)


FLAGS = ["-O1", "-ffp-contract=off", "-shared", "-fPIC"]
"""gcc flags: optimised (-O1 builds hemisphere's library in 3.2 s against 4.2 s at -O2,
with the same evaluation speed), but no fused multiply-adds, so the library computes
exactly what CasADi's virtual machine computes."""
BUILD_TIMEOUT_S = 900.0
"""Longest a library's gcc may run (s): a model whose C takes longer is solved on
CasADi's virtual machine (the docs' 143-slot district was still compiling after 28-41
min, 7 GB resident)."""
BUILD_MEMORY_BYTES = 4 << 30
"""Largest address space (bytes) a library's gcc may take: 4 GiB."""
NOT_BUILT = ".not-built"
"""Written beside the library when its build failed (see :mod:`avoidopt.nlp.codegen`)."""

if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:6]))
