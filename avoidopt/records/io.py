"""Atomic writes of records: a temporary file in the same folder, then a rename."""

from __future__ import annotations

import json
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

_WRITING = [0]
"""Atomic writes in progress; a termination signal waits for them (see ``defer_exit``)."""
_PENDING_EXIT: list[int] = []


def writing() -> bool:
    """Whether an atomic write is in progress."""
    return _WRITING[0] > 0


def defer_exit(code: int) -> None:
    """Exit with ``code`` as soon as the atomic write in progress has finished."""
    _PENDING_EXIT.append(code)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never half."""
    _WRITING[0] += 1
    try:
        _atomic_write_bytes(path, data)
    finally:
        _WRITING[0] -= 1
        if _PENDING_EXIT and not _WRITING[0]:
            os._exit(_PENDING_EXIT[0])


def _umask() -> int:
    """The process's umask (read by setting it, then restoring it at once)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


_UMASK_LOCK = threading.Lock()


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes it 0600; a record gets the mode any file of the user's gets
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (NaN and infinity become null)."""
    atomic_write_bytes(path, (json.dumps(_finite(obj), indent=1) + "\n").encode())


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def write_parquet(path: Path, columns: dict[str, list[Any]]) -> None:
    """Write a columnar table (Parquet), atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_arrays([_arrow_column(v) for v in columns.values()],
                                 names=list(columns))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def _arrow_column(values: list[Any]) -> Any:
    """One Parquet column; a column of floats goes straight from its buffer.

    ``pyarrow.array`` imports pandas on first use (0.2-0.3 s) to check whether it was
    handed a pandas object; trajectories and flown paths are float columns only, so a
    ``solve`` or ``simulate`` writes its tables without loading pandas.
    """
    import numpy as np
    import pyarrow as pa

    if values and all(type(v) is float for v in values):
        floats = np.ascontiguousarray(values, dtype=np.float64)
        return pa.Array.from_buffers(pa.float64(), len(floats), [None, pa.py_buffer(floats)])
    return pa.array(values)
