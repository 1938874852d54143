import json
import os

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
