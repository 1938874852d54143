"""A stand-in for ``run_case`` that worker processes can import: a timed, counted case.

It sleeps ``AVOIDOPT_TEST_CASE_S`` seconds (default 0.3) and leaves a file named by the
case's key in the folder ``AVOIDOPT_TEST_MARKS`` (when set) once it has finished, so a
test can count the cases its workers ran, in whatever process they ran.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any


def timed_case(base: Any, params: dict[str, Any], index: int, key: str, mode: str = "solve",
               episodes_at_once: int = 1) -> dict[str, Any]:
    """The row of a case that took ``AVOIDOPT_TEST_CASE_S`` seconds (status ``optimal``)."""
    time.sleep(float(os.environ.get("AVOIDOPT_TEST_CASE_S", "0.3")))
    marks = os.environ.get("AVOIDOPT_TEST_MARKS")
    if marks:
        (Path(marks) / key).write_text(f"{time.time():.6f}\n")
    return {"case": index, "key": key, "status": "optimal", "message": "",
            "certificate_passed": True, "wall_s": 0.0}
