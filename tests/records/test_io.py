import json
import os

import numpy as np
import pytest

from avoidopt.records import write_json
from avoidopt.records.io import atomic_write_bytes


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "result.json"
    write_json(path, {"v": 1})

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_non_finite_numbers_become_null(tmp_path):
    path = tmp_path / "r.json"
    write_json(path, {"a": float("nan"), "b": [1.0, float("inf")]})
    assert json.loads(path.read_text()) == {"a": None, "b": [1.0, None]}


def test_creates_folders(tmp_path):
    atomic_write_bytes(tmp_path / "x" / "y" / "z.bin", b"ok")
    assert (tmp_path / "x" / "y" / "z.bin").read_bytes() == b"ok"


def test_sigterm_mid_run_leaves_the_old_record_and_no_temporary_file(tmp_path):
    """An interrupted simulate: the previous episode.json stays whole, nothing else left."""
    import signal
    import subprocess
    import sys
    import time

    import yaml

    from tests.conftest import ROOT

    data = yaml.safe_load((ROOT / "scenarios" / "four-cylinders-trap.yaml").read_text())
    data.setdefault("simulation", {})["duration_s"] = 600.0  # minutes of cycles: still running
    scenario = tmp_path / "trap.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    out.mkdir()
    (out / "episode.json").write_text('{"old": true}\n')
    proc = subprocess.Popen([sys.executable, "-m", "avoidopt", "simulate", str(scenario),
                             "-o", str(out), "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # compiled and inside the loop by now
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    # between solves the handler exits 128 + 15; inside Ipopt the signal's default action
    # ends the process (avoidopt/limits.py: C code may never return to a handler), which a
    # shell reports as the same 143
    assert proc.returncode in (128 + signal.SIGTERM, -signal.SIGTERM), stderr
    assert "Traceback" not in stderr
    assert json.loads((out / "episode.json").read_text()) == {"old": True}
    assert [p.name for p in out.iterdir()] == ["episode.json"]


def test_a_signal_during_the_write_exits_after_the_rename(tmp_path, monkeypatch):
    """SIGTERM arriving mid-write: the write completes (the new file, whole), then exit."""
    from avoidopt.records import io

    path = tmp_path / "result.json"
    write_json(path, {"v": 1})
    exits = []
    monkeypatch.setattr(os, "_exit", exits.append)
    real_fsync = os.fsync

    def signal_arrives(fd):
        assert io.writing()
        io.defer_exit(143)  # what the handler does while a write is in progress
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", signal_arrives)
    write_json(path, {"v": 2})
    assert exits == [143]
    assert json.loads(path.read_text()) == {"v": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]
    io._PENDING_EXIT.clear()


def test_an_exception_during_the_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "result.json"
    write_json(path, {"v": 1})

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_same_scenario_same_record():
    """Reproducible: two fresh compiles of one scenario give the same record bit for bit
    (timings and the wall clock aside)."""
    import avoidopt
    from avoidopt.records import build_record

    recs = []
    for _ in range(2):
        problem = avoidopt.compile("polyhedron")
        recs.append(build_record(problem.solve()))
    for rec in recs:
        rec.pop("timings")
    assert json.dumps(recs[0], sort_keys=True) == json.dumps(recs[1], sort_keys=True)


def test_parquet_round_trip_keeps_values_and_types(tmp_path):
    import math

    import pyarrow.parquet as pq

    from avoidopt.records import write_parquet

    cols = {"t": [0.0, 0.5, float("nan")], "n": [1, 2, 3], "s": ["a", None, "c"],
            "mixed": [1.0, None, 2.0], "ok": [True, False, True]}
    write_parquet(tmp_path / "x.parquet", cols)
    back = pq.read_table(tmp_path / "x.parquet")
    assert back.column_names == list(cols)
    assert str(back.schema.field("t").type) == "double"
    t = back.column("t").to_pylist()
    assert t[:2] == [0.0, 0.5] and math.isnan(t[2])
    for name in ("n", "s", "mixed", "ok"):
        assert back.column(name).to_pylist() == cols[name]


def test_a_trajectory_table_says_each_columns_unit(tmp_path):
    """Issue 47, item 7 (in part): the Parquet file carried no units."""
    import pyarrow.parquet as pq

    import avoidopt
    from avoidopt.records import build_record, write_result
    from avoidopt.records.tables import load_trajectory

    rec = build_record(avoidopt.compile("hemisphere").solve())
    write_result(rec, tmp_path)
    schema = pq.read_schema(tmp_path / "trajectory.parquet")
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units == {"t": "s", "xc": "m", "yc": "m", "zc": "m", "gamma": "rad", "chi": "rad",
                     "V": "m/s", "alpha": "rad", "mu": "rad",
                     "throttle": "fraction of T_max(z, V)"}
    assert rec["units"]["throttle"] == units["throttle"]  # as the record says
    frame = load_trajectory(tmp_path)
    assert frame["zc_m"].tolist() == rec["trajectory"]["zc"]


def test_a_trajectory_reads_back_as_the_solution_gave_it(tmp_path):
    """Issue 47, item 7: ``to_dataframe`` and ``load_trajectory`` spoke two namings."""
    import pandas as pd

    import avoidopt
    from avoidopt.records import build_record, write_result
    from avoidopt.records.tables import load_trajectory

    sol = avoidopt.compile("hemisphere").solve()
    write_result(build_record(sol), tmp_path)
    for angles in ("rad", "deg"):
        pd.testing.assert_frame_equal(load_trajectory(tmp_path, angles),
                                      sol.to_dataframe(angles), check_exact=False,
                                      rtol=1e-12)
    assert "gamma_deg" in load_trajectory(tmp_path / "result.json", "deg")
    # a file from before its fields stated units reads the same (it stayed in radians)
    import pyarrow as pa
    import pyarrow.parquet as pq

    old = pq.read_table(tmp_path / "trajectory.parquet")
    bare = pa.schema([pa.field(f.name, f.type) for f in old.schema])  # no metadata
    pq.write_table(old.cast(bare), tmp_path / "trajectory.parquet")
    assert all(f.metadata is None for f in pq.read_schema(tmp_path / "trajectory.parquet"))
    pd.testing.assert_frame_equal(load_trajectory(tmp_path, "deg"), sol.to_dataframe("deg"),
                                  check_exact=False, rtol=1e-12)


def test_a_float_table_is_written_without_loading_pandas(tmp_path):
    """A fresh ``solve`` writes its trajectory without paying pandas' import."""
    import subprocess
    import sys

    code = ("import sys; from avoidopt.records import write_parquet; "
            f"write_parquet(__import__('pathlib').Path({str(tmp_path / 'x.parquet')!r}), "
            "{'t': [0.0, 1.0], 'x': [2.0, 3.0]}); print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_records_get_the_umask_mode_not_0600(tmp_path):
    """mkstemp makes its files 0600: a record shared with a team was unreadable (issue 35)."""
    import os
    import stat

    from avoidopt.records.io import atomic_write_bytes

    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "r.json", b"{}")
        assert stat.S_IMODE((tmp_path / "r.json").stat().st_mode) == 0o644
        os.umask(0o077)
        atomic_write_bytes(tmp_path / "s.json", b"{}")
        assert stat.S_IMODE((tmp_path / "s.json").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_a_full_disk_leaves_the_old_pair_whole(tmp_path, monkeypatch):
    """A record's two files are written in full first: a failure changes neither (row 9)."""
    import errno

    from avoidopt.records import io

    io.atomic_write_files([(tmp_path / "a.parquet", b"old a"), (tmp_path / "b.json", b"old b")])
    real = io._write_beside
    calls = []

    def second_fails(path, data):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(io, "_write_beside", second_fails)
    with pytest.raises(OSError, match="No space"):
        io.atomic_write_files([(tmp_path / "a.parquet", b"new a"),
                               (tmp_path / "b.json", b"new b")])
    assert (tmp_path / "a.parquet").read_bytes() == b"old a"
    assert (tmp_path / "b.json").read_bytes() == b"old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.parquet", "b.json"]


def test_a_level_start_is_recorded_without_solver_residue(solved):
    # hemisphere starts at x = y = 0, gamma = chi = 0 and ends wings level (mu_f = 0):
    # Ipopt leaves 1e-17 there; the record writes the zeros the constraints ask for
    problem, sol, record = solved("hemisphere")
    assert np.max(np.abs(sol.x[0, [0, 1, 3, 4]])) < 1e-12
    tr = record["trajectory"]
    assert [tr[k][0] for k in ("xc", "yc", "gamma", "chi")] == [0.0, 0.0, 0.0, 0.0]
    values = [v for k, col in tr.items() for v in col] + record["terminal_input"]
    assert not [v for v in values if v != 0.0 and abs(v) < 1e-12]
    assert tr["zc"][0] == sol.x[0, 2] and tr["V"][-1] == sol.x[-1, 5]  # the rest as solved
