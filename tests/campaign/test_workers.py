"""Where cases run: a worker that dies costs one row, and workers die with the campaign."""

import pytest

from tests.conftest import ROOT


def stand_in_case(base, params, index, key, mode="solve", episodes_at_once=1):
    """A case for the pool tests: kills its own worker when ``params`` say so."""
    import os
    import signal
    import time

    if params.get("crash"):
        os.kill(os.getpid(), signal.SIGKILL)
    if params.get("sleep"):
        time.sleep(params["sleep"])
    return {"case": index, "key": key, "status": "optimal", "message": "", "wall_s": 0.0}


def test_a_case_that_kills_its_worker_is_a_crashed_row_and_the_run_goes_on():
    """It was exit 3 BrokenProcessPool with no row: a case that always crashes blocked the
    campaign for good (issue 35, row 6)."""
    from avoidopt.campaign.workers import run_pool

    args = [({"crash": i == 2}, i, f"k{i}", "solve") for i in range(5)]
    rows = []
    run_pool(None, args, 2, rows.append, case=stand_in_case)
    assert sorted(r["case"] for r in rows) == [0, 1, 2, 3, 4]
    by_case = {r["case"]: r for r in rows}
    assert by_case[2]["status"] == "crashed" and "died" in by_case[2]["message"]
    assert all(by_case[i]["status"] == "optimal" for i in (0, 1, 3, 4))


def _proc(pid, what):
    """``/proc/PID/WHAT`` as text, or "" once the process is gone."""
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/{what}").read_text().replace("\0", " ")
    except OSError:
        return ""


def _alive(pid):
    stat = _proc(pid, "stat")
    return bool(stat) and stat.rsplit(")", 1)[1].split()[0] != "Z"


def _children(pid):
    import os

    out = []
    for d in os.listdir("/proc"):
        stat = _proc(d, "stat") if d.isdigit() else ""
        if stat and int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d))
    return out


def test_pool_workers_die_with_a_killed_campaign():
    """SIGKILL to the campaign's process left its workers running indefinitely (row 5)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    if not os.path.isdir("/proc"):
        pytest.skip("no /proc")
    code = ("from avoidopt.campaign.workers import run_pool\n"
            "from tests.campaign.test_workers import stand_in_case\n"
            "args = [({'sleep': 60}, i, f'k{i}', 'solve') for i in range(2)]\n"
            "run_pool(None, args, 2, print, case=stand_in_case)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=str(ROOT))
    try:
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)  # the spawned workers start (imports: a few seconds)
            workers = [c for c in _children(proc.pid) if "spawn_main" in _proc(c, "cmdline")]
        assert len(workers) == 2
        time.sleep(2.0)  # the initializer has run in both
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not [w for w in workers if _alive(w)]
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_dask_task_that_kills_its_workers_is_a_crashed_row():
    """KilledWorker ended the run with exit 3 and no row (issue 35, row 6).

    The scheduler blames every task that was on a worker when it died: a case queued
    behind the culprit on the dying workers may be a crashed row too. The run goes on and
    every case has its row.
    """
    from avoidopt.campaign.workers import run_dask

    args = [({"crash": i == 1}, i, f"k{i}", "solve") for i in range(3)]
    rows = []
    run_dask({"a": 1}, args, 2, "local", rows.append, case=stand_in_case)
    by_case = {r["case"]: r for r in rows}
    assert sorted(by_case) == [0, 1, 2]
    assert by_case[1]["status"] == "crashed" and "worker" in by_case[1]["message"]
    assert {by_case[0]["status"], by_case[2]["status"]} <= {"optimal", "crashed"}
