"""What the process may use while Ipopt runs: memory checked first, signals that end it.

Ipopt's linear solver (MUMPS) and its BLAS (OpenBLAS) allocate when the solve starts; under
an address-space limit (``ulimit -v``) that leaves them too little, OpenBLAS spins in its
allocator for ever, inside C, where no Python signal handler can run. So the limit is
checked before Ipopt starts (:func:`check_memory`), and a command line that asked for it
(:func:`end_on_signals`) has SIGTERM and Ctrl-C end the process at once while Ipopt runs
(no record is being written then; records are renamed into place after).
"""

from __future__ import annotations

import contextlib
import re
import resource
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

IPOPT_HEADROOM_BYTES = 96 << 20
"""Address space (bytes) Ipopt, MUMPS and OpenBLAS take at the start of a solve beyond
what the process holds (buea-campus: 77 MiB measured), before the model's own share."""
BYTES_PER_NONZERO = 512
"""Address space (bytes) per nonzero of the Jacobian and the Hessian that MUMPS's factors
may take (its fill-in, generously)."""


START_BYTES = 768 << 20
"""Address space (bytes) the numerical libraries reserve as they load (OpenBLAS starts its
threads then: at ``ulimit -v 700000`` it fails and raises SIGINT on itself)."""


def check_start() -> None:
    """Refuse to start under an address-space limit the numerical libraries cannot load in.

    Raises:
        MemoryLimitError: With the limit and :data:`START_BYTES`, in MiB.
    """
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY and soft < START_BYTES:
        raise MemoryLimitError(
            f"the memory limit (ulimit -v) of {soft >> 20} MiB is below the {START_BYTES >> 20}"
            " MiB avoidopt's numerical libraries reserve as they load: raise the limit")


class MemoryLimitError(MemoryError):
    """The process's memory limit leaves Ipopt too little to start."""


def _address_space_bytes() -> int | None:
    """The process's address space now (bytes), from ``/proc/self/status``; None elsewhere."""
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return None
    found = re.search(r"^VmSize:\s+(\d+)\s+kB", text, re.MULTILINE)
    return int(found.group(1)) * 1024 if found else None


def check_memory(nonzeros: int) -> None:
    """Refuse to start Ipopt where the address-space limit leaves it too little.

    Raises:
        MemoryLimitError: With the limit, what the process holds and what a solve of
            ``nonzeros`` (Jacobian and Hessian) needs, in MiB.
    """
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return
    held = _address_space_bytes()
    if held is None:
        return
    need = IPOPT_HEADROOM_BYTES + BYTES_PER_NONZERO * nonzeros
    if held + need > soft:
        mib = 1 << 20
        raise MemoryLimitError(
            f"the memory limit (ulimit -v) of {soft // mib} MiB leaves {(soft - held) // mib}"
            f" MiB, and Ipopt needs about {need // mib} MiB more to start: raise the limit")


_END_ON_SIGNALS = False


def end_on_signals() -> None:
    """Have SIGTERM and Ctrl-C end the process at once while Ipopt runs (the CLI's ask)."""
    global _END_ON_SIGNALS
    _END_ON_SIGNALS = True


_SIGNAL_HOOKS: list[Callable[[], None]] = []


@contextlib.contextmanager
def before_signal_exit(hook: Callable[[], None]) -> Iterator[None]:
    """While in the block, ``hook()`` runs when SIGTERM or Ctrl-C ends the process.

    The command line's handler ends the process with ``os._exit`` (no finalizers run): a
    pool of workers registers here what must not be left behind.
    """
    _SIGNAL_HOOKS.append(hook)
    try:
        yield
    finally:
        _SIGNAL_HOOKS.remove(hook)


def run_signal_hooks() -> None:
    """Run the :func:`before_signal_exit` hooks (each one's failure ignored: the exit goes on)."""
    for hook in list(_SIGNAL_HOOKS):
        with contextlib.suppress(Exception):
            hook()


@contextlib.contextmanager
def ipopt_running() -> Iterator[None]:
    """While Ipopt runs: SIGTERM and SIGINT end the process (the system's default).

    Only if :func:`end_on_signals` was asked and this is the main thread; the handlers
    before are put back after.
    """
    if not _END_ON_SIGNALS or threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, signal.SIG_DFL) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
