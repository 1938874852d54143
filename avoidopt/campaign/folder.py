"""A campaign's output folder: owned by one run at a time, its files checked before use.

A run holds ``OUTDIR/.campaign.lock`` (an exclusive ``flock`` on a file that names its
process and host) from before it reads ``campaign.json`` until it has gathered
``results.parquet``, so a second run into the folder, of this campaign or another, is
refused with one line instead of mixing rows or solving every case twice. The kernel
drops the lock of a process that dies, however it dies; the next run takes it over.
A damaged ``campaign.json`` is a one-line error with the remedy; a damaged part is set
aside (``*.parquet.damaged``) and its case runs again.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import time
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from avoidopt.errors import CampaignError, InputError, Problem

LOCK_NAME = ".campaign.lock"
"""The lock file in a campaign's folder (present while a run owns it)."""
PARQUET_MAGIC = b"PAR1"


class RunStoppedError(CampaignError):
    """A run that stopped before its last case: a failed write, a lost scheduler.

    The rows written before are kept; :func:`avoidopt.campaign.run.run_campaign` adds
    which cases have none and that running the same command again runs them.
    """


def _owner(fd: int) -> dict[str, Any]:
    """The record in an open lock file (empty if there is none or it is not one)."""
    for _ in range(20):  # an owner writes its record just after it has the lock
        raw = os.pread(fd, 4096, 0)
        if raw:
            break
        time.sleep(0.01)
    try:
        rec = json.loads(raw.decode("utf-8", "replace"))
    except ValueError:
        return {}
    return rec if isinstance(rec, dict) else {}


def _alive(pid: Any) -> bool:
    """Whether process ``pid`` of this host exists."""
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _refuse(outdir: Path, owner: dict[str, Any], lock: Path, remote: bool) -> InputError:
    who = f"process {owner.get('pid', '?')} on {owner.get('host', '?')}"
    what = f" (campaign {owner['campaign']!r}, since {owner.get('since', '?')})" \
        if owner.get("campaign") else ""
    then = (f"if it is no longer running, delete {lock}" if remote else
            "wait for it to end, or give another folder")
    return InputError([Problem(str(outdir), "", f"in use: {who} is running a campaign into "
                                                f"it{what}; {then}")])


def _lock_fd(outdir: Path, path: Path) -> tuple[int, bool]:
    """An open file descriptor of the lock file, flock-ed when the file system can.

    Returns the descriptor and whether the kernel holds the lock for it.
    """
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = _owner(fd)
            os.close(fd)
            raise _refuse(outdir, owner, path, remote=False) from None
        except (OSError, ImportError) as exc:  # no locks here (ENOLCK, EOPNOTSUPP; Windows)
            warnings.warn(f"{outdir}: cannot lock {path.name} ({exc}): only the process and "
                          "host it names guard this folder", stacklevel=3)
            return fd, False
        # the last owner may have removed the file (and a new run made another) between
        # the open and the lock: then this lock guards nothing; take the file that is there
        try:
            st, now = os.fstat(fd), os.stat(path)
            if (st.st_dev, st.st_ino) == (now.st_dev, now.st_ino):
                return fd, True
        except FileNotFoundError:
            pass
        os.close(fd)


@contextlib.contextmanager
def owned(outdir: Path, campaign: str) -> Iterator[dict[str, Any]]:
    """Own ``outdir`` for the block: refuse if a live run owns it, take over a dead one's.

    Yields the record of the run whose lock was taken over (empty if none was left).

    Raises:
        InputError: One line naming the folder and the owner's process and host.
    """
    path = Path(outdir) / LOCK_NAME
    fd, kernel = _lock_fd(Path(outdir), path)
    try:
        host = socket.gethostname()
        old = _owner(fd) if os.fstat(fd).st_size else {}
        if old and old.get("pid") != os.getpid():
            # held by the kernel: whoever wrote the record on this host is gone; on another
            # host its locks may not reach here (a file system shared without them)
            if old.get("host") != host:
                raise _refuse(Path(outdir), old, path, remote=True)
            if not kernel and _alive(old.get("pid")):
                raise _refuse(Path(outdir), old, path, remote=False)
        mine = {"pid": os.getpid(), "host": host, "campaign": campaign,
                "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(mine).encode(), 0)
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        raise
    try:
        yield old
    finally:
        with contextlib.suppress(OSError):
            path.unlink()  # before the lock goes, so the next owner makes a new file
        os.close(fd)


def read_meta(meta: Path) -> dict[str, Any] | None:
    """The folder's ``campaign.json``, or None if it has none.

    Raises:
        InputError: One line naming the file and the remedy, if it cannot be read.
    """
    try:
        text = meta.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise InputError([Problem(str(meta), "", f"cannot read: {exc.strerror}")]) from None
    try:
        old = json.loads(text)
    except ValueError as exc:
        why = f"damaged (not JSON: {exc})"
    else:
        if isinstance(old, dict) and "hash" in old:
            return old
        why = "damaged (not a campaign's record)"
    raise InputError([Problem(str(meta), "", f"{why}: delete the folder to start over, or "
                                             "only this file to keep the rows in parts/ "
                                             "(if they are of this campaign)")])


def intact(path: Path) -> bool:
    """Whether ``path`` is a whole Parquet file: its magic at both ends, a footer that fits.

    Reads 12 bytes: a part cut short, or one that is not Parquet at all, fails.
    """
    try:
        with path.open("rb") as fh:
            head = fh.read(4)
            size = fh.seek(0, os.SEEK_END)
            if size < 12:
                return False
            fh.seek(size - 8)
            tail = fh.read(8)
    except OSError:
        return False
    footer = int.from_bytes(tail[:4], "little")
    return head == PARQUET_MAGIC and tail[4:] == PARQUET_MAGIC and footer <= size - 12


def set_aside(path: Path, why: str) -> None:
    """Rename a damaged part to ``*.damaged`` (its case then runs again), with a warning."""
    aside = path.with_name(path.name + ".damaged")
    try:
        os.replace(path, aside)
    except OSError as exc:
        raise RunStoppedError(f"cannot set the damaged part {path} aside: "
                              f"{exc.strerror}") from None
    warnings.warn(f"{path}: damaged ({why}), set aside as {aside.name}; its case runs "
                  "again", stacklevel=3)


def done_parts(parts: Path) -> set[str]:
    """Keys of the folder's whole parts; each damaged one set aside with a warning."""
    done = set()
    for p in sorted(parts.glob("*.parquet")):
        if intact(p):
            done.add(p.stem)
        else:
            set_aside(p, "not a whole Parquet file")
    return done


def write_failed(path: Path, exc: OSError) -> RunStoppedError:
    """The error of a write that failed (a full disk, a file system gone read-only)."""
    code = f" (errno {exc.errno}, {errno.errorcode.get(exc.errno, '?')})" if exc.errno else ""
    return RunStoppedError(f"cannot write {path}: {exc.strerror or exc}{code}")


def ranges(indices: Iterable[int], most: int = 8) -> str:
    """``0-3, 7, 9-12``: sorted indices as runs, at most ``most`` of them, then ``...``."""
    runs: list[list[int]] = []
    for i in sorted(indices):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    text = ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs[:most])
    return text + (", ..." if len(runs) > most else "")


def missing_note(outdir: Path, cases: Iterable[Any]) -> str:
    """Which of ``cases`` have no row in ``outdir`` yet, and that a resume runs them."""
    cases = list(cases)
    have = {p.stem for p in (Path(outdir) / "parts").glob("*.parquet")}
    missing = [c.index for c in cases if c.key not in have]
    kept = len(cases) - len(missing)
    if not missing:
        return (f"every case has its row in {outdir}/parts (kept): run the same command "
                "again to gather them")
    return (f"{kept} of {len(cases)} cases have rows in {outdir} (kept), {len(missing)} have "
            f"none (case{'s' if len(missing) > 1 else ''} {ranges(missing)}): run the same "
            "command again to run them")
