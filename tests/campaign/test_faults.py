"""Campaign faults (issue 48): a folder owned by one run, full disks, damaged files, a lost
scheduler. Each was an internal error (exit 3), mixed rows or a run that went on solving."""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

import avoidopt.campaign.run as run_module
from avoidopt.campaign import load_campaign, run_campaign
from avoidopt.cli import app
from tests.campaign.cluster import BIN, start_cluster
from tests.campaign.stand_in import timed_case
from tests.conftest import ROOT

runner = CliRunner()

HEMISPHERE = str(ROOT / "scenarios" / "hemisphere.yaml")
LOCK = ".campaign.lock"


def _campaign(folder: Path, name: str = "tiny", chi=(-2.0, 2.0), count: int = 2) -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({
        "name": name, "base": HEMISPHERE, "grid": {"initial_state.chi_deg": list(chi)},
        "samples": {"count": count, "seed": 3,
                    "fields": {"initial_state.yc_m": {"uniform": [-20.0, 20.0]}}}}))
    return path


def _one_line(res) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output, res.output
    return lines[0]


@pytest.fixture
def stand_in(monkeypatch, tmp_path):
    """Cases of 0.3 s that leave a mark per finished case, in any worker process."""
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setattr(run_module, "run_case", timed_case)
    monkeypatch.setenv("AVOIDOPT_TEST_MARKS", str(marks))
    monkeypatch.setenv("AVOIDOPT_TEST_CASE_S", "0.3")
    return marks


# -- 1. two runs into one folder ---------------------------------------------------------

def test_a_second_run_into_a_folder_in_use_is_refused_naming_its_owner(tmp_path):
    """Two campaigns into one -o both exited 0 with their rows mixed; the same campaign
    twice ran every case twice. A killed owner's lock is taken over by the next run."""
    path = _campaign(tmp_path, count=4)  # 8 real solves: the owner is busy for seconds
    out = tmp_path / "out"
    owner = subprocess.Popen([str(BIN / "avoidopt"), "batch", str(path), "-o", str(out)],
                             env={**os.environ, "AVOIDOPT_CODEGEN": "off"},
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):
            if (out / "campaign.json").exists() or owner.poll() is not None:
                break
            time.sleep(0.05)
        assert owner.poll() is None, "the owner ended before the test could start"
        other = _campaign(tmp_path, name="other", chi=(5.0,), count=1)
        for args in ([str(path), "--limit", "1"], [str(other)]):
            res = runner.invoke(app, ["batch", *args, "-o", str(out)])
            assert res.exit_code == 2
            line = _one_line(res)
            assert str(out) in line and f"process {owner.pid} on" in line, line
            assert owner.poll() is None, "refused after the owner had finished"
        assert json.loads((out / "campaign.json").read_text())["name"] == "tiny"
    finally:
        owner.kill()  # SIGKILL: its lock file stays, naming a process that is gone
        owner.wait()
    assert json.loads((out / LOCK).read_text())["pid"] == owner.pid
    summary = run_campaign(load_campaign(path), out, limit=1)  # taken over
    assert summary.ran == 1 and not (out / LOCK).exists()
    assert {r["param:initial_state.chi_deg"] for r in summary.rows} <= {-2.0, 2.0}


def test_the_folder_is_owned_before_its_campaign_json_is_read(tmp_path, stand_in):
    """Two runs started at once both found no campaign.json and both wrote theirs: the
    lock comes first, so the second is refused before it reads or writes anything."""
    from avoidopt.campaign.folder import owned

    out = tmp_path / "out"
    out.mkdir()
    with owned(out, "someone else"):
        res = runner.invoke(app, ["batch", str(_campaign(tmp_path)), "-o", str(out)])
    assert res.exit_code == 2 and f"process {os.getpid()} on" in _one_line(res)
    assert not (out / "campaign.json").exists() and not list(stand_in.iterdir())
    # a lock naming a process of this host that is gone is taken over; one of another
    # host (its locks may not reach this one) is refused with the remedy
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    assert run_campaign(load_campaign(_campaign(tmp_path)), out).ran == 4
    (out / LOCK).write_text(json.dumps({"pid": 1, "host": "elsewhere.example"}))
    res = runner.invoke(app, ["batch", str(_campaign(tmp_path)), "-o", str(out)])
    assert res.exit_code == 2 and "elsewhere.example" in _one_line(res)
    assert f"delete {out / LOCK}" in res.output


# -- 2. a write that fails ---------------------------------------------------------------

@pytest.mark.parametrize("workers", [1, 2])
def test_a_full_disk_stops_the_run_at_once_and_keeps_the_rows(tmp_path, monkeypatch, stand_in,
                                                               workers):
    """The pool went on solving every queued case for 27 s after the failed write, then
    'internal error: OSError: [Errno 28]', exit 3."""
    path = _campaign(tmp_path, chi=(-2.0, -1.0, 1.0, 2.0), count=4)  # 16 cases
    out = tmp_path / "out"
    real_write, written, full = run_module.write_parquet, [], [True]

    def write(target, columns):
        if target.parent.name == "parts" and full[0] and len(written) >= 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(target, columns)
        written.append(target)

    monkeypatch.setattr(run_module, "write_parquet", write)
    res = runner.invoke(app, ["batch", str(path), "-o", str(out), "--workers", str(workers)])
    assert res.exit_code == 2
    line = _one_line(res)
    assert "No space left on device" in line and "errno 28" in line
    assert "2 of 16 cases have rows" in line and "14 have none" in line
    assert "run the same command again" in line
    solved = len(list(stand_in.iterdir()))
    time.sleep(1.0)  # no worker left to solve into the void
    assert len(list(stand_in.iterdir())) == solved <= 3 + workers
    parts = sorted(p.name for p in (out / "parts").iterdir())
    assert parts == sorted(p.name for p in written)  # kept, and no temporary file behind
    full[0] = False  # space again: the resume runs the missing cases
    monkeypatch.setenv("AVOIDOPT_TEST_CASE_S", "0")
    res = runner.invoke(app, ["batch", str(path), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["skipped"] == 2 and info["ran"] == 14 and info["rows"] == 16


# -- 3. a damaged part -------------------------------------------------------------------

def test_a_damaged_part_is_set_aside_and_its_case_run_again(tmp_path, monkeypatch, stand_in):
    """Every resume solved its new cases, then 'internal error: ArrowInvalid', exit 3; the
    damaged case was never run again."""
    monkeypatch.setenv("AVOIDOPT_TEST_CASE_S", "0")
    camp = load_campaign(_campaign(tmp_path))
    out = tmp_path / "out"
    assert run_campaign(camp, out, limit=2).ran == 2
    cut = sorted((out / "parts").glob("*.parquet"))[0]
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    with pytest.warns(UserWarning, match=f"{cut.name}: damaged.*set aside.*runs again"):
        summary = run_campaign(camp, out)
    assert summary.skipped == 1 and summary.ran == 3 and len(summary.rows) == 4
    assert (out / "parts" / (cut.name + ".damaged")).exists()
    assert len(pd.read_parquet(out / "results.parquet")) == 4
    # whole at both ends, not inside: set aside when the rows are gathered, run next time
    bad = sorted((out / "parts").glob("*.parquet"))[-1]
    bad.write_bytes(b"PAR1" + b"\x07" * 40 + (20).to_bytes(4, "little") + b"PAR1")
    with pytest.warns(UserWarning, match=f"{bad.name}: damaged"):
        assert len(run_campaign(camp, out).rows) == 3
    assert run_campaign(camp, out).ran == 1
    assert len(pd.read_parquet(out / "results.parquet")) == 4


# -- 4. a damaged campaign.json ----------------------------------------------------------

def test_a_damaged_campaign_json_is_one_line_naming_the_file_and_the_remedy(tmp_path,
                                                                            stand_in):
    """It was 'internal error: JSONDecodeError', exit 3, on every run."""
    path = _campaign(tmp_path)
    out = tmp_path / "out"
    assert runner.invoke(app, ["batch", str(path), "-o", str(out), "--limit", "2"]
                         ).exit_code == 0
    meta = out / "campaign.json"
    meta.write_text(meta.read_text()[:40])
    res = runner.invoke(app, ["batch", str(path), "-o", str(out)])
    assert res.exit_code == 2
    line = _one_line(res)
    assert str(meta) in line and "damaged" in line and "delete the folder" in line
    meta.unlink()  # the remedy that keeps the rows: they are of this campaign
    res = runner.invoke(app, ["batch", str(path), "-o", str(out), "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["skipped"] == 2


# -- 5. an output folder that cannot be one ----------------------------------------------

def test_an_output_that_is_a_file_or_read_only_is_one_line_naming_o(tmp_path, monkeypatch,
                                                                    stand_in):
    """'internal error: FileExistsError' and 'OSError: [Errno 30]', exit 3 (solve and
    simulate: one line naming -o, exit 2)."""
    path = _campaign(tmp_path)
    file = tmp_path / "results.txt"
    file.write_text("not a folder\n")
    res = runner.invoke(app, ["batch", str(path), "-o", str(file)])
    assert res.exit_code == 2
    assert "-o" in (line := _one_line(res)) and "is a file" in line
    assert file.read_text() == "not a folder\n"
    import tempfile

    def read_only(*_a, **_k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", read_only)  # every write begins with one
    res = runner.invoke(app, ["batch", str(path), "-o", str(tmp_path / "ro")])
    assert res.exit_code == 2
    assert "-o" in (line := _one_line(res)) and "Read-only file system" in line
    assert not list(stand_in.iterdir())  # refused before any case ran


# -- 6. the Dask scheduler lost ----------------------------------------------------------

def test_a_lost_dask_scheduler_ends_the_run_at_once_with_one_line(tmp_path):
    """The scheduler SIGKILLed after 3 rows: 60 s, then 'internal error:
    ClosedClientError', exit 3; or waiting until killed. Cases of 1 s stand in (the
    worker imports them from tests/)."""
    env = {**os.environ, "AVOIDOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT),
           "AVOIDOPT_TEST_CASE_S": "1.0"}
    procs: list[subprocess.Popen] = []
    batch = None
    try:
        address = start_cluster(tmp_path, 1, env, procs)
        path = _campaign(tmp_path, chi=(-2.0, -1.0, 1.0, 2.0, 3.0), count=2)  # 10 cases
        out = tmp_path / "out"
        code = ("import sys; import avoidopt.campaign.run as r; "
                "from tests.campaign.stand_in import timed_case; r.run_case = timed_case; "
                "from avoidopt.cli import main; sys.argv[0] = 'avoidopt'; main()")
        batch = subprocess.Popen([sys.executable, "-c", code, "batch", str(path), "-o",
                                  str(out), "--scheduler", address], cwd=ROOT, env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(1200):
            if len(list(out.glob("parts/*.parquet"))) >= 3 or batch.poll() is not None:
                break
            time.sleep(0.05)
        assert batch.poll() is None, batch.communicate()
        procs[0].send_signal(signal.SIGKILL)
        killed = time.perf_counter()
        try:
            _, stderr = batch.communicate(timeout=40)
        except subprocess.TimeoutExpired:
            pytest.fail("the run was still waiting 40 s after its scheduler was lost")
        took = time.perf_counter() - killed
        assert took < 30 and batch.returncode == 2, (took, batch.returncode, stderr)
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and f"lost the Dask scheduler {address}" in lines[0], stderr
        kept = len(list(out.glob("parts/*.parquet")))
        assert kept >= 3 and f"{kept} of 10 cases have rows" in lines[0]
        assert "run the same command again" in lines[0]
        assert not (out / LOCK).exists()
    finally:
        for p in ([batch] if batch is not None else []) + procs:
            p.kill()
            p.wait(timeout=20)


def test_ctrl_c_on_batch_leaves_no_leaked_semaphores(tmp_path):
    """Issue 47, item 12: Ctrl-C (SIGINT to the whole foreground group, workers too) ended
    with the resource tracker's "5 leaked semaphore objects" warning."""
    path = _campaign(tmp_path, count=10)  # 20 real solves on 2 workers: busy for seconds
    out = tmp_path / "out"
    run = subprocess.Popen([str(BIN / "avoidopt"), "batch", str(path), "-o", str(out),
                            "--workers", "2"], env={**os.environ, "AVOIDOPT_CODEGEN": "off"},
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        for _ in range(1200):  # until the pool is running: its first row is written
            if (out / "parts").is_dir() and any((out / "parts").iterdir()) \
                    or run.poll() is not None:
                break
            time.sleep(0.05)
        assert run.poll() is None, "the campaign ended before the test could interrupt it"
        os.killpg(run.pid, signal.SIGINT)  # as a terminal's Ctrl-C does
        _, stderr = run.communicate(timeout=60)  # until every process holding stderr is gone
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 130, stderr
    assert "leaked" not in stderr and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[0] == "interrupted"
