"""Where a campaign's cases run: a local pool of processes, or a Dask cluster.

A dying worker costs one ``crashed`` row, never the run.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

from avoidopt.campaign.folder import RunStoppedError
from avoidopt.errors import CampaignError
from avoidopt.limits import before_signal_exit


def parquet_cell(value: Any) -> Any:
    """A Parquet-friendly scalar: vectors as JSON text."""
    return json.dumps(value) if isinstance(value, list | dict) else value


def _die_with_parent() -> None:
    """Pool worker initializer: die with the campaign's process, however it ends (Linux).

    SIGKILL, SIGTERM or Ctrl-C to ``avoidopt batch`` left its workers running (about 200 MB
    each); the kernel's parent-death signal ends them when their parent goes.
    """
    import ctypes
    import os
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        return
    if os.getppid() == 1:  # the parent went before the signal was set
        os._exit(1)


def crashed_row(params: dict[str, Any], index: int, key: str, why: str) -> dict[str, Any]:
    """The row of a case whose worker process died running it (status ``crashed``)."""
    return {"case": index, "key": key,
            **{f"param:{k}": parquet_cell(v) for k, v in params.items()},
            "status": "crashed", "message": why, "wall_s": float("nan")}


def run_pool(base: Any, args: list[tuple], workers: int,
             finish: Callable[[dict[str, Any]], None],
             case: Callable[..., dict[str, Any]]) -> None:
    """Cases on a local pool of ``workers`` spawned processes; a crash costs one row.

    When a worker dies (a crash in native code, the OOM killer), the pool breaks and every
    unfinished case with it. Those are run again one at a time on a pool of one, so the
    case the next death comes with is the one that kills workers: it becomes a
    ``crashed`` row, and the rest go on in parallel again. ``case`` is
    :func:`avoidopt.campaign.run.run_case` (or a stand-in of its signature that the
    workers can import).
    """
    from concurrent.futures.process import BrokenProcessPool

    queue = list(args)
    isolate = False
    while queue:
        with ProcessPoolExecutor(1 if isolate else workers, mp_context=get_context("spawn"),
                                 initializer=_die_with_parent) as pool, \
                before_signal_exit(lambda pool=pool: _release(pool)):
            if isolate:
                a = queue.pop(0)
                try:
                    row = pool.submit(case, base, *a, workers).result()
                except BrokenProcessPool:
                    row = crashed_row(a[0], a[1], a[2], "the worker process died running "
                                      "this case (a crash or a signal); run on its own, it "
                                      "killed its worker again")
                    isolate = False  # found: the others go on in parallel
                finish(row)
                continue
            futures = {pool.submit(case, base, *a, workers): a for a in queue}
            done: set[str] = set()
            try:
                for fut in as_completed(futures):
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        continue  # run again below
                    done.add(futures[fut][2])
                    finish(row)
            except BaseException:  # a failed write, a fail-fast streak, Ctrl-C: stop now
                _stop(pool, futures)
                raise
            queue = [a for a in queue if a[2] not in done]
            isolate = bool(queue)


def _release(pool: ProcessPoolExecutor) -> None:
    """At a signal's exit: the pool's workers killed, its queues' semaphores released.

    The process ends with ``os._exit``, past the finalizers that unlink the semaphores of
    the pool's queues; the resource tracker then reported them leaked ("There appear to be
    5 leaked semaphore objects") after every Ctrl-C.
    """
    import multiprocessing.util

    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, AttributeError):
            proc.kill()
    multiprocessing.util._run_finalizers(0)  # the semaphores' (priority 0), not the joins


def _stop(pool: ProcessPoolExecutor, futures: Any) -> None:
    """End a pool now: its queued cases cancelled, the cases running killed with their workers.

    Leaving the pool's block would otherwise wait for every case already handed to it: a
    full disk went on solving the whole queue (27 s) before the error was shown.
    """
    for f in futures:
        f.cancel()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, AttributeError):
            proc.kill()
    # the pool sees its workers gone at once; waiting for it to wind down releases its
    # queues' semaphores (a process ending without that has them reported leaked)
    pool.shutdown(wait=True, cancel_futures=True)


def run_dask(base: Any, args: list[tuple], workers: int, scheduler: str,
             finish: Callable[[dict[str, Any]], None],
             case: Callable[..., dict[str, Any]]) -> int:
    """Cases as Dask tasks, on a ``LocalCluster`` (``local``) or a running scheduler.

    The base scenario is one task every case depends on (computed again if lost); returns
    the number of workers the scheduler had when the tasks were submitted. A case is told how many
    run at once on one machine: the most threads the workers of one host have. A case
    whose workers die until the scheduler gives up on it (``KilledWorker``) is a
    ``crashed`` row; the run goes on. The scheduler blames every task that was on a
    worker when it died, so a case queued behind the culprit may be a crashed row too.
    ``case`` as for :func:`run_pool`.
    """
    from dask.distributed import Client, LocalCluster
    from dask.distributed import as_completed as dask_completed
    from distributed.client import ClosedClientError, FutureCancelledError
    from distributed.comm import CommClosedError
    from distributed.scheduler import KilledWorker

    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=WORKER_WAIT_S)
        except OSError as exc:
            raise CampaignError(f"cannot reach Dask scheduler {scheduler}: {exc}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise CampaignError(f"no worker joined Dask scheduler {scheduler} in "
                                 f"{WORKER_WAIT_S:.0f} s") from None
        found = client.scheduler_info()["workers"].values()
        count = len(found)
        per_host: dict[str, int] = {}
        for w in found:
            host = str(w.get("host", ""))
            per_host[host] = per_host.get(host, 0) + int(w.get("nthreads", 1))
        at_once = max(per_host.values(), default=1)
        # the base as a task of its own, not scattered data: when the worker holding it
        # dies the scheduler computes it again, so the cases that need it are run again
        # rather than lost (scattered data cannot be recovered)
        shared = [client.submit(_hold, base, pure=False)]

        def submit(a: tuple) -> Any:
            fut = client.submit(case, shared[0], *a, at_once, pure=False)
            by_key[fut.key] = a
            return fut

        by_key: dict[str, tuple] = {}
        tries: dict[str, int] = {}
        futures = [submit(a) for a in args]
        pending = dask_completed(futures)
        try:
            for fut in pending:
                a = by_key[fut.key]
                try:
                    row = fut.result()
                except KilledWorker:  # the scheduler's own verdict, after its retries
                    row = crashed_row(a[0], a[1], a[2], "its Dask workers died running it "
                                      "until the scheduler gave up on it (KilledWorker)")
                except FutureCancelledError as exc:
                    if lost_scheduler(client, exc):
                        raise RunStoppedError(f"lost the Dask scheduler {scheduler} (its "
                                              "connection closed)") from None
                    # lost with a worker that died: run it again, so only a case that keeps
                    # killing workers becomes a row
                    tries[a[2]] = tries.get(a[2], 0) + 1
                    if tries[a[2]] <= DASK_LOST_RETRIES:
                        if shared[0].status in ("cancelled", "lost", "error"):
                            shared[0] = client.submit(_hold, base, pure=False)
                        again = submit(a)
                        futures.append(again)
                        pending.add(again)
                        continue
                    row = crashed_row(a[0], a[1], a[2], f"its Dask task was lost with its "
                                      f"worker {tries[a[2]]} times (FutureCancelledError)")
                finish(row)
        except CampaignError:
            if client.status == "running":
                client.cancel(futures)
            raise
        return count
    except (ClosedClientError, CommClosedError) as exc:  # gone while asked or submitted to
        raise RunStoppedError(f"lost the Dask scheduler {scheduler} "
                              f"({type(exc).__name__})") from None
    finally:
        _close(client, cluster)


def lost_scheduler(client: Any, exc: BaseException) -> bool:
    """Whether a cancelled Dask future says the client lost its scheduler.

    On a closed connection the client cancels every future at once (reason
    ``scheduler-connection-lost``) and tries to reconnect for its timeout; tasks submitted
    again meanwhile were never answered (a run waited until killed).
    """
    return (getattr(exc, "reason", None) == "scheduler-connection-lost"
            or client.status not in ("running", "newly-created"))


def _close(client: Any, cluster: Any) -> None:
    """Close the client (bounded: it may be reconnecting to a dead scheduler) and cluster.

    A client stopped while it reconnects logs the cancelled attempt's traceback (the
    run's one-line error says what happened): its loggers are quiet meanwhile.
    """
    import logging

    quiet = client.status not in ("running", "newly-created")
    loggers = [logging.getLogger(n) for n in ("distributed.client", "distributed.utils")]
    levels = [lg.level for lg in loggers]
    if quiet:
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
    try:
        client.close(timeout=CLOSE_WAIT_S)
    except Exception:  # noqa: BLE001 - a client that cannot close cleanly is left behind
        pass
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)
    if cluster is not None:
        cluster.close()


def _hold(value: Any) -> Any:
    """A task that is its argument: the base, held by the cluster as a recomputable result."""
    return value


DASK_LOST_RETRIES = 3
"""Times a Dask task lost with a dying worker is submitted again before it is a row."""
WORKER_WAIT_S = 60.0
"""How long a run waits for a scheduler to answer and for its first worker."""
CLOSE_WAIT_S = 10.0
"""How long a run waits for its Dask client to close (after a lost scheduler: ~2 s)."""
