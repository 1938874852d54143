"""Running a campaign: cases on a local process pool or a Dask cluster, a Parquet row each.

Every finished case is written at once to ``OUTDIR/parts/<case key>.parquet`` (atomically),
so an interrupted campaign keeps its finished rows and a new run skips them; the rows are
gathered into ``OUTDIR/results.parquet`` at the end. Each worker process compiles a problem
structure once and re-solves it for every case that shares it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from avoidopt.campaign.spec import Campaign, Case, changes_for
from avoidopt.campaign.summary import tails
from avoidopt.errors import AvoidoptError, CampaignError, Problem, ScenarioError
from avoidopt.records.io import write_json, write_parquet

_BASES: dict[str, Any] = {}
_PROBLEMS: dict[str, Any] = {}
_KEEP_PROBLEMS = 4
"""Compiled structures a worker keeps (the oldest is dropped beyond that)."""


def _encode(value: Any) -> Any:
    """A Parquet-friendly scalar: vectors as JSON text."""
    return json.dumps(value) if isinstance(value, list | dict) else value


def problem_key(scenario: Any) -> str:
    """Key of what an :class:`~avoidopt.problem.AvoidanceProblem` holds of a scenario.

    That is all of it but the initial state and input, which
    :meth:`~avoidopt.problem.AvoidanceProblem.solve` takes as arguments.
    """
    dump = scenario.model_dump(mode="json", exclude={"initial_state", "initial_input"})
    blob = json.dumps({"scenario": dump, "pvs": [pv.to_record() for pv in scenario.pvs]},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def episode_row(scenario: Any, episodes_at_once: int = 1) -> dict[str, Any]:
    """Fly one closed-loop episode of ``scenario``: the row of a ``mode: simulate`` case.

    ``episodes_at_once``: how many the campaign flies at once on this machine (for
    ``simulation.second_guess: auto``); ``second_guess`` says whether a helper raced.

    ``solve_s_*`` are percentiles of the wall times of each cycle's own solve (retries
    included: when its plan was ready), ``cycle_s_*`` the same with the last-chance probe
    added (all a cycle computes before its deadline); ``solve_wall_s`` and
    ``cycle_wall_s`` are the times themselves, ``cycle_cpu_s`` the CPU time the process
    had in them; ``deadline_misses_starved`` counts the misses in which it had the
    processor for less than half the wall time (the machine's doing). ``trigger_plan``
    says what the first trigger flew: the cycle's own solve or the previous probe's plan,
    and its status.
    ``min_clearance_m`` is the verifier's lower bound on the flown samples' distance from
    the PVs (below zero: inside); ``certificate_passed`` its flown-path check.
    """
    # imported in the worker, on first use: the driver process needs none of them
    from avoidopt.control import simulate
    from avoidopt.problem import AvoidanceProblem
    from avoidopt.records.episode import build_episode_record, cycle_cpus, cycle_walls
    from avoidopt.verify import check_episode, flown_clearance_m

    rec = build_episode_record(simulate(AvoidanceProblem(scenario),
                                        episodes_at_once=episodes_at_once))
    cycles = rec["cycles"]
    wall = cycle_walls(cycles)
    solve = [c["wall_s"] for c in cycles]
    iterations = [c["iterations"] for c in cycles] + [
        c["probe"]["iterations"] for c in cycles if c["probe"] and "iterations" in c["probe"]]
    return {"status": "safe" if rec["safe"] else "unsafe", "safe": bool(rec["safe"]),
            "trigger_time_s": rec["trigger_time_s"],
            "trigger_plan": next((f'{t["plan_from"]}: {t["plan_status"]}'
                                  for t in rec["triggers"]), None),
            "solves": len(cycles),
            "deadline_s": rec["deadline_s"],
            "deadline_misses": rec["deadline_misses"],
            "deadline_misses_starved": rec["deadline_misses_starved"],
            "probe_misses": rec["probe_misses"],
            "second_guess": rec["second_guess"]["used"],
            **tails("solve_s", solve), **tails("cycle_s", wall),
            "iterations_max": max(iterations, default=None),
            "min_gauge": rec["min_gauge"]["min_gauge"] if rec["min_gauge"] else None,
            "min_clearance_m": flown_clearance_m(rec),
            "solve_wall_s": [round(w, 6) for w in solve],
            "cycle_wall_s": [round(w, 6) for w in wall],
            "cycle_cpu_s": [round(w, 6) for w in cycle_cpus(cycles)],
            "certificate_passed": bool(check_episode(rec)["passed"])}


@dataclass(frozen=True)
class Base:
    """A campaign's base scenario as tasks carry it: data with every file inlined.

    Workers of a cluster share no files with the client, so a task never holds a path
    (:func:`avoidopt.scenario.portable`).

    Attributes:
        data: The validated scenario, aircraft and GeoJSON footprints inlined.
        source: The file it came from (named in problems, never read).
        label: Its name.
    """

    data: dict[str, Any]
    source: str
    label: str

    @property
    def hash(self) -> str:
        """Hash of the whole resolved base (aircraft and footprints inlined), 16 hex."""
        blob = json.dumps(self.data, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @classmethod
    def load(cls, path: str) -> Base:
        """Read and validate the base scenario at ``path`` (or a built-in name)."""
        from avoidopt.scenario import load_scenario, portable

        sc = load_scenario(path)
        return cls(portable(sc), sc.source, sc.label)


def run_case(base: Base | str, params: dict[str, Any], index: int, key: str,
             mode: str = "solve", episodes_at_once: int = 1) -> dict[str, Any]:
    """Run one case in this process; never raises (failures are the row's status).

    ``base`` is a :class:`Base`, or a path (read in this process, once).
    ``episodes_at_once``: cases the run has in flight at once on this machine.
    """
    # imported in the worker, on first use: the driver process needs none of them
    from avoidopt.ocp import resolve
    from avoidopt.problem import AvoidanceProblem
    from avoidopt.records import build_record
    from avoidopt.scenario import validate_scenario

    t = time.perf_counter()
    row: dict[str, Any] = {"case": index, "key": key,
                           **{f"param:{k}": _encode(v) for k, v in params.items()}}
    try:
        if isinstance(base, str):
            if base not in _BASES:
                _BASES[base] = Base.load(base)
            base = _BASES[base]
        sc = validate_scenario(changes_for(params, base.data), base.source, None, base.label)
        if mode == "simulate":
            row.update(episode_row(sc, episodes_at_once))
            row["wall_s"] = time.perf_counter() - t
            row[WORKER_KEY] = f"{socket.gethostname()}:{os.getpid()}"
            return row
        # a problem object re-solves from a new initial state and input through parameters;
        # anything else in the scenario (PVs, options, bounds) needs its own object
        skey = problem_key(sc)
        problem = _PROBLEMS.get(skey)
        if problem is None:
            problem = AvoidanceProblem(sc)
            _PROBLEMS[skey] = problem
            while len(_PROBLEMS) > _KEEP_PROBLEMS:
                _PROBLEMS.pop(next(iter(_PROBLEMS)))
            sol = problem.solve(init="reference")
        else:  # same structure: new state and input through parameters only
            d = resolve(sc)
            sol = problem.solve(x0=d.x0, u0=d.u0, init="reference", t0_s=0.0)
        rec = build_record(sol)
        cert = rec["certificate"]
        row.update({
            "status": sol.status, "iterations": sol.iterations,
            "solve_s": sol.timings["solve_s"], "objective": sol.objective,
            "min_gauge": min((pv["min_gauge"] for pv in rec["prohibited_volumes"]),
                             default=None),
            "between_nodes_min_gauge": min((v["min_gauge"] for v in
                                            cert["between_nodes"]["pvs"].values()),
                                           default=None),
            "certificate_passed": bool(cert["passed"]), "message": sol.message,
        })
    except AvoidoptError as exc:
        row.update({"status": "input_error", "message": str(exc).splitlines()[0]})
    except Exception as exc:  # a bug in one case must not end the campaign
        row.update({"status": "error", "message": f"{type(exc).__name__}: {exc}"})
    row["wall_s"] = time.perf_counter() - t
    row[WORKER_KEY] = f"{socket.gethostname()}:{os.getpid()}"
    return row


WORKER_KEY = "_worker"
"""Row key naming the process that ran a case (taken off before the row is written)."""


@dataclass
class Summary:
    """What a run did."""

    total: int
    skipped: int
    ran: int
    wall_s: float
    rows: list[dict[str, Any]]
    results: Path
    workers: int = 1
    """Worker processes that finished a case in this run (host and process id of each);
    with no case run, the workers the run had."""

    @property
    def throughput(self) -> float:
        """Cases solved per second of wall time in this run."""
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0


def _as_text_where_types_differ(tables: list[Any]) -> list[Any]:
    """The tables with every column whose scalar type differs between them cast to text.

    A grid value is written as YAML gives it, so one key's values can be an int in one
    case and text in another; a column Arrow cannot promote becomes text in every part.
    """
    import pyarrow as pa

    types: dict[str, set[Any]] = {}
    for t in tables:
        for f in t.schema:
            types.setdefault(f.name, set()).add(f.type)
    clash = {name for name, ts in types.items() if len(ts - {pa.null()}) > 1
             and all(pa.types.is_primitive(t) or pa.types.is_string(t) for t in ts)}
    out = []
    for t in tables:
        for name in clash & set(t.column_names):
            i = t.column_names.index(name)
            t = t.set_column(i, name, t.column(i).cast(pa.string()))
        out.append(t)
    return out


def _gather(outdir: Path) -> list[dict[str, Any]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted((outdir / "parts").glob("*.parquet"))
    if not parts:
        return []
    tables = [pq.read_table(p) for p in parts]
    try:
        table = pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowTypeError, pa.ArrowInvalid):  # e.g. a grid of [1e-6, -5]: text and int
        table = pa.concat_tables(_as_text_where_types_differ(tables),
                                 promote_options="permissive")
    table = table.sort_by("case")
    write_parquet(outdir / "results.parquet", table.to_pydict())
    return table.to_pylist()


def crowded_helpers(campaign: Campaign, base: Base, cases: list[Case], workers: int,
                    cores: int | None = None) -> str | None:
    """Why ``workers`` local workers leave the second-guess helpers no core, if they do.

    Each episode with ``simulation.second_guess: process`` solves in two processes at
    once: its worker and its helper. ``cores``: default this machine's.
    """
    if campaign.spec.mode != "simulate":
        return None
    default = base.data.get("simulation", {}).get("second_guess", "auto")
    if not any(c.params.get("simulation.second_guess", default) == "process" for c in cases):
        return None  # ``auto`` races only where each episode has a spare core
    from avoidopt.control.second import cores as cores_here
    from avoidopt.control.second import helpers_fit

    cores = cores or cores_here()
    if helpers_fit(workers, cores):
        return None
    return (f"second_guess: process with {workers} workers on {cores} cores: the helper "
            "processes have no core of their own and slow the workers (--workers "
            f"{max(1, cores // 2)} gives each one)")


def run_campaign(campaign: Campaign, outdir: str | Path, workers: int = 1,
                 scheduler: str | None = None, limit: int | None = None,
                 progress: Callable[[dict[str, Any]], None] | None = None) -> Summary:
    """Run the cases of ``campaign`` not yet in ``outdir``.

    Args:
        campaign: The loaded campaign.
        outdir: Output folder (``campaign.json``, ``parts/``, ``results.parquet``).
        workers: Worker processes (local pool, or a Dask ``LocalCluster``).
        scheduler: None for the local pool; ``local`` for a Dask ``LocalCluster``; else the
            address of a running Dask scheduler.
        limit: Run at most this many new cases (the rest waits for the next run).
        progress: Called with each finished row.
    """
    outdir = Path(outdir)
    meta = outdir / "campaign.json"
    # a bad base scenario stops here, before anything is written or any task runs
    base = Base.load(campaign.base_path)
    base_hash = base.hash
    if meta.exists():
        old = json.loads(meta.read_text(encoding="utf-8"))
        if old.get("hash") != campaign.hash:
            raise ScenarioError([Problem(str(outdir), "", f"holds campaign {old.get('name')!r} "
                                         f"({old.get('hash')}), not this one "
                                         f"({campaign.hash}): use another folder")])
        if old.get("base_hash") != base_hash:
            was = old.get("base_hash") or "not recorded"
            raise ScenarioError([Problem(str(outdir), "", f"base scenario {campaign.base_path} "
                                         f"has changed since this folder's rows were run "
                                         f"(its hash {was}, now {base_hash}): its rows and "
                                         "new ones would mix; use another folder")])
    write_json(meta, {"name": campaign.label, "hash": campaign.hash, "base_hash": base_hash,
                      "source": str(campaign.source), "base": campaign.base_path,
                      "cases": len(campaign.cases), "spec": campaign.spec.model_dump(mode="json")})
    parts = outdir / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    done = {p.stem for p in parts.glob("*.parquet")}
    todo = [c for c in campaign.cases if c.key not in done]
    skipped = len(campaign.cases) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    t = time.perf_counter()

    args = [(c.params, c.index, c.key, campaign.spec.mode) for c in todo]
    if scheduler is None and (crowded := crowded_helpers(campaign, base, todo, workers)):
        warnings.warn(crowded, stacklevel=2)
    streak = FailFast(parts, min(FAIL_FAST, len(args)))

    ran_on: set[str] = set()

    def finish(row: dict[str, Any]) -> None:
        """Write a finished row; raise :class:`CampaignError` if the run must stop."""
        if (who := row.pop(WORKER_KEY, None)) is not None:
            ran_on.add(who)
        write_parquet(parts / f"{row['key']}.parquet", {k: [v] for k, v in row.items()})
        if progress is not None:
            progress(row)
        streak.check(row)

    if scheduler is not None:
        used = _run_dask(base, args, workers, scheduler, finish)
    elif workers <= 1:
        used = 1
        for a in args:
            finish(run_case(base, *a, 1))
    else:
        used = workers
        _run_pool(base, args, workers, finish)
    wall = time.perf_counter() - t
    rows = _gather(outdir)
    # the workers that ran cases, not those the scheduler had at submission (some die)
    return Summary(len(campaign.cases), skipped, len(todo), wall, rows,
                   outdir / "results.parquet", len(ran_on) or used)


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
            **{f"param:{k}": _encode(v) for k, v in params.items()},
            "status": "crashed", "message": why, "wall_s": float("nan")}


def _run_pool(base: Base, args: list[tuple], workers: int,
              finish: Callable[[dict[str, Any]], None],
              case: Callable[..., dict[str, Any]] | None = None) -> None:
    """Cases on a local pool of ``workers`` spawned processes; a crash costs one row.

    When a worker dies (a crash in native code, the OOM killer), the pool breaks and every
    unfinished case with it. Those are run again one at a time on a pool of one, so the
    case the next death comes with is the one that kills workers: it becomes a
    ``crashed`` row, and the rest go on in parallel again. ``case`` is :func:`run_case`
    (or a stand-in of the same signature, importable by the workers).
    """
    from concurrent.futures.process import BrokenProcessPool

    case = run_case if case is None else case
    queue = list(args)
    isolate = False
    while queue:
        with ProcessPoolExecutor(1 if isolate else workers, mp_context=get_context("spawn"),
                                 initializer=_die_with_parent) as pool:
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
            except CampaignError:
                for f in futures:
                    f.cancel()
                raise
            queue = [a for a in queue if a[2] not in done]
            isolate = bool(queue)


FAIL_FAST = 3
"""A run stops when its first this many finished cases all failed the same way."""


class FailFast:
    """Stops a run whose first cases all fail with one message (numbers aside).

    Their rows are removed again, so that a run after the fix does not skip them.
    """

    def __init__(self, parts: Path, first: int) -> None:
        self.parts, self.first = parts, first
        self.seen: list[dict[str, Any]] = []

    def check(self, row: dict[str, Any]) -> None:
        """Take a finished row; raise :class:`CampaignError` when the streak is complete."""
        if self.first < 1 or len(self.seen) >= self.first:
            return
        self.seen.append(row)
        if len(self.seen) < self.first:
            return
        failed = all(r["status"] in ("input_error", "error") for r in self.seen)
        messages = {re.sub(r"[-+]?\d[\d.e+-]*", "#", str(r.get("message"))) for r in self.seen}
        if failed and len(messages) == 1:
            for r in self.seen:
                (self.parts / f"{r['key']}.parquet").unlink(missing_ok=True)
            raise CampaignError(f"stopped: the first {self.first} cases all failed the same "
                                 f"way ({self.seen[0]['status']}): {self.seen[0]['message']}")


def _run_dask(base: Base, args: list[tuple], workers: int, scheduler: str,
              finish: Callable[[dict[str, Any]], None],
              case: Callable[..., dict[str, Any]] | None = None) -> int:
    """Cases as Dask tasks, on a ``LocalCluster`` (``local``) or a running scheduler.

    The base scenario is one task every case depends on (computed again if lost); returns
    the number of workers the scheduler had when the tasks were submitted. A case is told how many
    run at once on one machine: the most threads the workers of one host have. A case
    whose workers die until the scheduler gives up on it (``KilledWorker``) is a
    ``crashed`` row; the run goes on. The scheduler blames every task that was on a
    worker when it died, so a case queued behind the culprit may be a crashed row too.
    ``case`` as for :func:`_run_pool`.
    """
    case = run_case if case is None else case
    from dask.distributed import Client, LocalCluster
    from dask.distributed import as_completed as dask_completed
    from distributed.client import FutureCancelledError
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
                except FutureCancelledError:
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
            client.cancel(futures)
            raise
        return count
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _hold(value: Any) -> Any:
    """A task that is its argument: the base, held by the cluster as a recomputable result."""
    return value


DASK_LOST_RETRIES = 3
"""Times a Dask task lost with a dying worker is submitted again before it is a row."""
WORKER_WAIT_S = 60.0
"""How long a run waits for a scheduler to answer and for its first worker."""
