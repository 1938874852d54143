"""Build a generated C file into the cache entry's library, detached from the caller.

Run as ``python _build.py CC SOURCE TARGET MARKER`` by :func:`avoidopt.nlp.codegen.start_build`.
It imports nothing from avoidopt, so it starts at once; the library is renamed into place
whole, and the source folder and the marker are removed whatever happens.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path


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
        os.replace(out, target)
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
