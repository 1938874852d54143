"""Records as tables: pandas DataFrames for notebooks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def _folder_file(path: str | Path, name: str) -> Path:
    p = Path(path)
    return p / name if p.is_dir() else p


_UNIT_SUFFIX = {"s": "s", "m": "m", "m/s": "mps", "rad": "rad"}
"""A column's name suffix by its unit (the unit-free throttle has none)."""


def load_trajectory(path: str | Path, angles: str = "rad") -> pd.DataFrame:
    """The trajectory of a solve, one row per node: the columns of ``Solution.to_dataframe``.

    ``t_s``, ``xc_m``, ``yc_m``, ``zc_m``, ``gamma_rad``, ``chi_rad``, ``V_mps``,
    ``alpha_rad``, ``mu_rad``, ``throttle`` (angles in ``_deg`` with ``angles="deg"``):
    each name from the file's column and the unit its Parquet field states (for a file
    written before the fields stated units, the unit a record's column has).

    Args:
        path: ``trajectory.parquet``, its ``result.json``, or the folder holding them.
        angles: ``rad`` or ``deg``.
    """
    import pyarrow.parquet as pq

    if angles not in ("rad", "deg"):
        raise ValueError(f"angles must be 'rad' or 'deg', got {angles!r}")
    p = _folder_file(path, "trajectory.parquet")
    if p.suffix == ".json":
        p = p.with_name("trajectory.parquet")
    from avoidopt.records.io import COLUMN_UNITS

    table = pq.read_table(p)
    frame = table.to_pandas()
    names = {}
    for f in table.schema:
        # a file from before the fields said their units (2026-12-24): the record's units
        unit = (f.metadata or {}).get(b"unit", b"").decode() or COLUMN_UNITS.get(f.name, "")
        suffix = _UNIT_SUFFIX.get(unit)
        if unit == "rad" and angles == "deg":
            frame[f.name] = np.degrees(frame[f.name])
            suffix = "deg"
        if suffix and not f.name.endswith(f"_{suffix}"):
            names[f.name] = f"{f.name}_{suffix}"
    return frame.rename(columns=names)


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
