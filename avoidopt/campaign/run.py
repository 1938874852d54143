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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from avoidopt.campaign.folder import (
    RunStoppedError,
    done_parts,
    missing_note,
    owned,
    read_meta,
    set_aside,
    write_failed,
)
from avoidopt.campaign.spec import Campaign, Case, changes_for
from avoidopt.campaign.summary import tails
from avoidopt.campaign.workers import parquet_cell, run_dask, run_pool
from avoidopt.errors import AvoidoptError, CampaignError, Problem, ScenarioError
from avoidopt.records.io import writable_folder, write_json, write_parquet

_BASES: dict[str, Any] = {}
_PROBLEMS: dict[str, Any] = {}
_KEEP_PROBLEMS = 4
"""Compiled structures a worker keeps (the oldest is dropped beyond that)."""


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
    from avoidopt.scenario import for_episode
    from avoidopt.verify import check_episode, flown_clearance_m

    rec = build_episode_record(simulate(AvoidanceProblem(for_episode(scenario)),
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
                           **{f"param:{k}": parquet_cell(v) for k, v in params.items()},
                           WORKER_KEY: f"{socket.gethostname()}:{os.getpid()}"}
    try:
        if isinstance(base, str):
            if base not in _BASES:
                _BASES[base] = Base.load(base)
            base = _BASES[base]
        sc = validate_scenario(changes_for(params, base.data, base.source), base.source, None,
                               base.label)
        if mode in ("simulate", "approach"):
            if mode == "simulate":
                row.update(episode_row(sc, episodes_at_once))
            else:
                from avoidopt.experiments.fig12 import approach_row

                row.update(approach_row(sc))
            row["wall_s"] = time.perf_counter() - t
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

    tables = []
    for p in sorted((outdir / "parts").glob("*.parquet")):
        try:
            tables.append(pq.read_table(p))
        except (OSError, pa.ArrowException) as exc:  # whole at its ends, not inside
            set_aside(p, f"{type(exc).__name__}: {str(exc).splitlines()[0]}"[:200])
    if not tables:
        return []
    try:
        table = pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowTypeError, pa.ArrowInvalid):  # e.g. a grid of [1e-6, -5]: text and int
        table = pa.concat_tables(_as_text_where_types_differ(tables),
                                 promote_options="permissive")
    table = table.sort_by("case")
    try:
        write_parquet(outdir / "results.parquet", table.to_pydict())
    except OSError as exc:
        raise write_failed(outdir / "results.parquet", exc) from None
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
                 progress: Callable[[dict[str, Any]], None] | None = None,
                 option: str = "outdir") -> Summary:
    """Run the cases of ``campaign`` not yet in ``outdir``.

    The run owns the folder while it runs (:func:`avoidopt.campaign.folder.owned`): a
    second run into it is refused. A write that fails (a full disk) or a lost Dask
    scheduler stops the run at once; the rows written before are kept and the error says
    which cases have none.

    Args:
        campaign: The loaded campaign.
        outdir: Output folder (``campaign.json``, ``parts/``, ``results.parquet``).
        workers: Worker processes (local pool, or a Dask ``LocalCluster``).
        scheduler: None for the local pool; ``local`` for a Dask ``LocalCluster``; else the
            address of a running Dask scheduler.
        limit: Run at most this many new cases (the rest waits for the next run).
        progress: Called with each finished row.
        option: How errors about ``outdir`` name it (the command line's ``-o``).

    Raises:
        InputError: A folder that cannot be written, is owned by a live run, or holds
            another campaign or a damaged ``campaign.json``.
        CampaignError: The run stopped (the first cases all failed alike, a write failed,
            the scheduler was lost or never answered).
    """
    outdir = Path(outdir)
    # a bad base scenario stops here, before anything is written or any task runs
    base = Base.load(campaign.base_path)
    writable_folder(outdir, option)
    with owned(outdir, campaign.label):
        todo, skipped = _prepare(campaign, base, outdir, limit)
        t = time.perf_counter()
        try:
            used, ran_on = _run(campaign, base, outdir, todo, workers, scheduler, progress)
            wall = time.perf_counter() - t
            rows = _gather(outdir)
        except RunStoppedError as exc:
            raise RunStoppedError(f"{exc}; {missing_note(outdir, campaign.cases)}") from None
    # the workers that ran cases, not those the scheduler had at submission (some die)
    return Summary(len(campaign.cases), skipped, len(todo), wall, rows,
                   outdir / "results.parquet", len(ran_on) or used)


def _prepare(campaign: Campaign, base: Base, outdir: Path,
             limit: int | None) -> tuple[list[Case], int]:
    """Check and record the folder's campaign; the cases to run and the number skipped."""
    meta = outdir / "campaign.json"
    base_hash = base.hash
    old = read_meta(meta)
    if old is not None:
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
    try:
        write_json(meta, {"name": campaign.label, "hash": campaign.hash,
                          "base_hash": base_hash, "source": str(campaign.source),
                          "base": campaign.base_path, "cases": len(campaign.cases),
                          "spec": campaign.spec.model_dump(mode="json")})
        (outdir / "parts").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_failed(meta, exc) from None
    done = done_parts(outdir / "parts")
    todo = [c for c in campaign.cases if c.key not in done]
    skipped = len(campaign.cases) - len(todo)
    return (todo if limit is None else todo[:limit]), skipped


def _run(campaign: Campaign, base: Base, outdir: Path, todo: list[Case], workers: int,
         scheduler: str | None, progress: Callable[[dict[str, Any]], None] | None,
         ) -> tuple[int, set[str]]:
    """Run ``todo``, writing each row as it comes; the workers had and those that ran."""
    parts = outdir / "parts"
    args = [(c.params, c.index, c.key, campaign.spec.mode) for c in todo]
    if scheduler is None and (crowded := crowded_helpers(campaign, base, todo, workers)):
        warnings.warn(crowded, stacklevel=3)
    streak = FailFast(parts, min(FAIL_FAST, len(args)))

    ran_on: set[str] = set()

    def finish(row: dict[str, Any]) -> None:
        """Write a finished row; raise :class:`CampaignError` if the run must stop."""
        if (who := row.pop(WORKER_KEY, None)) is not None:
            ran_on.add(who)
        path = parts / f"{row['key']}.parquet"
        try:
            write_parquet(path, {k: [v] for k, v in row.items()})
        except OSError as exc:  # a full disk: stop now, not after solving every case
            raise write_failed(path, exc) from None
        if progress is not None:
            progress(row)
        streak.check(row)

    if scheduler is not None:
        used = run_dask(base, args, workers, scheduler, finish, run_case)
    elif workers <= 1:
        used = 1
        for a in args:
            finish(run_case(base, *a, 1))
    else:
        used = workers
        run_pool(base, args, workers, finish, run_case)
    return used, ran_on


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
