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
    atomic_write_files([(path, data)])


def atomic_write_files(files: list[tuple[Path, bytes]]) -> None:
    """Write several files as one: every one in full beside its target first, then renamed.

    A full disk or a refused write fails before any target changes, so a reader never sees
    one file of a record beside another record's other file (it sees the old pair, or,
    between the renames, microseconds apart, the new first file and the old second).
    """
    _WRITING[0] += 1
    try:
        tmps: list[tuple[Path, Path]] = []
        try:
            for path, data in files:
                tmps.append((_write_beside(Path(path), data), Path(path)))
            for tmp, path in tmps:
                os.replace(tmp, path)
        except BaseException:
            for tmp, _ in tmps:
                tmp.unlink(missing_ok=True)
            raise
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


def _write_beside(path: Path, data: bytes) -> Path:
    """``data`` in a temporary file beside ``path`` (synced, the umask's mode); its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes it 0600; a record gets the mode any file of the user's gets
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def writable_folder(folder: Path, option: str = "-o") -> Path:
    """``folder``, made if missing, after checking a file can be written in it.

    Raises:
        InputError: One line naming ``option``: a file in the way, or no permission.
    """
    from avoidopt.errors import InputError, Problem

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError([Problem("<command line>", option, f"{folder} is a file, not a "
                                                             "folder")])
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError([Problem("<command line>", option, f"cannot write in {folder}: "
                                                             f"{exc.strerror}")]) from None
    return folder


def default_folder(label: str, source: str, record: str, force: bool = False) -> Path:
    """``results/<label>``, the folder a command writes ``record`` into when given no ``-o``.

    The label is the scenario's ``name:``, which an edited copy keeps: refused, unless
    ``force``, when the folder already holds a ``record`` of another scenario file
    (``source``), so that one scenario's results never silently replace another's.

    Raises:
        InputError: One line naming ``-o``: the folder and the file its record came from.
    """
    from avoidopt.errors import InputError, Problem

    folder = Path("results") / label
    try:
        other = json.loads((folder / record).read_text())["scenario"]["source"]
    except (OSError, ValueError, KeyError, TypeError):  # none there, or not one of ours
        return folder
    if not force and isinstance(other, str) and not _same_file(other, source):
        raise InputError([Problem("<command line>", "-o", (
            f"{folder} holds the {record} of {other}, not of {source}: give -o FOLDER, or "
            "--force to replace it"))])
    return folder


def _same_file(a: str, b: str) -> bool:
    """Whether two scenario sources name one file (or, not files, are the same string)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a == b


def json_bytes(obj: Any) -> bytes:
    """``obj`` as indented JSON (NaN and infinity become null)."""
    return (json.dumps(_finite(obj), indent=1) + "\n").encode()


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (NaN and infinity become null)."""
    atomic_write_bytes(path, json_bytes(obj))


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


COLUMN_UNITS = {"t": "s", "xc": "m", "yc": "m", "zc": "m", "gamma": "rad", "chi": "rad",
                "V": "m/s", "alpha": "rad", "mu": "rad", "throttle": "fraction of T_max(z, V)",
                "tracking_error_m": "m"}
"""The unit of each column a record's tables may hold (a field's ``unit`` in Parquet)."""


def parquet_bytes(columns: dict[str, list[Any]]) -> bytes:
    """A columnar table as Parquet bytes; a known column's field says its unit (``unit``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = [_arrow_column(v) for v in columns.values()]
    fields = [pa.field(name, a.type, metadata={"unit": COLUMN_UNITS[name]}
                       if name in COLUMN_UNITS else None)
              for name, a in zip(columns, arrays, strict=True)]
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def write_parquet(path: Path, columns: dict[str, list[Any]]) -> None:
    """Write a columnar table (Parquet), atomically."""
    atomic_write_bytes(path, parquet_bytes(columns))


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
