"""A Dask scheduler and workers started as separate processes, as on a cluster (tests)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent
"""The venv's scripts (``dask``, ``avoidopt``)."""


def start(cmd: list[str], cwd: Path, log: Path, env: dict) -> subprocess.Popen:
    """Run ``cmd`` in ``cwd`` (made if missing), its output into ``log``."""
    cwd.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log.open("w"),
                            stderr=subprocess.STDOUT)


def _until(ready, poll_s: float) -> None:
    for _ in range(600):
        if ready():
            return
        time.sleep(poll_s)


def start_cluster(tmp_path: Path, workers: int, env: dict, procs: list[subprocess.Popen],
                  poll_s: float = 0.05) -> str:
    """A scheduler and ``workers`` single-threaded workers, all registered; its address.

    The processes are appended to ``procs`` as they start (the caller ends them).
    """
    address_file = tmp_path / "scheduler.json"
    procs.append(start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                        "0", "--no-dashboard", "--scheduler-file", str(address_file)],
                       tmp_path / "scheduler", tmp_path / "scheduler.log", env))
    _until(lambda: address_file.exists() and address_file.stat().st_size > 0, poll_s)
    address = json.loads(address_file.read_text())["address"]
    log = tmp_path / "workers.log"
    procs.append(start([str(BIN / "dask"), "worker", address, "--nworkers", str(workers),
                        "--nthreads", "1", "--no-dashboard"], tmp_path / "workers", log, env))
    # every worker up before the run, so that it sees them all
    _until(lambda: log.read_text().count("Registered to") >= workers, poll_s)
    return address
