"""Build a generated C file into the cache entry's library, detached from the caller.

Run as ``python _build.py CC SOURCE TARGET MARKER`` by :func:`avoidopt.nlp.codegen.start_build`.
It imports nothing from avoidopt, so it starts at once; the library is renamed into place
whole, and the source folder and the marker are removed whatever happens.
"""

from __future__ import annotations

import hashlib
import os
import shutil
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


def compile_library(cc: str, source: Path, out: Path) -> bool:
    """Compile ``source`` into the shared library ``out``; whether it worked."""
    proc = subprocess.run([cc, *FLAGS, str(source), "-o", str(out), "-lm"],
                          capture_output=True, text=True)
    return proc.returncode == 0


def main(cc: str, source: str, target: str, marker: str) -> int:
    src = Path(source)
    out = src.with_suffix(".so")
    try:
        if not compile_library(cc, src, out):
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

if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:5]))
