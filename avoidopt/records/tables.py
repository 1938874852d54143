"""Records as tables: pandas DataFrames for notebooks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd


def _folder_file(path: str | Path, name: str) -> Path:
    p = Path(path)
    return p / name if p.is_dir() else p


def load_trajectory(path: str | Path) -> pd.DataFrame:
    """The trajectory of a solve, one row per node (SI units, rad).

    Args:
        path: ``trajectory.parquet``, its ``result.json``, or the folder holding them.
    """
    p = _folder_file(path, "trajectory.parquet")
    if p.suffix == ".json":
        p = p.with_name("trajectory.parquet")
    return pd.read_parquet(p)


def load_flown(path: str | Path) -> pd.DataFrame:
    """The flown path of an episode, one row per sample (``episode.json`` or its folder)."""
    record = load_record(_folder_file(path, "episode.json"))
    return pd.DataFrame(record["flown"])


def load_cycles(path: str | Path) -> pd.DataFrame:
    """The solves of an episode, one row per cycle (``episode.json`` or its folder)."""
    record = load_record(_folder_file(path, "episode.json"))
    rows = []
    for c in record["cycles"]:
        probe = c.get("probe") or {}
        rows.append({**{k: v for k, v in c.items() if k != "probe"},
                     **{f"probe_{k}": v for k, v in probe.items()}})
    return pd.DataFrame(rows)


def load_record(path: str | Path) -> dict[str, Any]:
    """A ``result.json`` or ``episode.json`` as a dict."""
    return json.loads(Path(path).read_text(encoding="utf-8"))
