"""A cycle's second guess, solved in a second process while the loop solves the first.

In the sequential loop a configured guess that fails spends its whole share of the
deadline before the first fallback starts (:meth:`avoidopt.control.Simulator.solve`).
With ``simulation.second_guess: process`` (and with ``auto``, the default, where each
episode has a spare core: :func:`racing`) a second guess (the latest plan shifted, or the
first fallback) starts at the same time, in a helper process with its own copy of the
problem; whichever finds a plan first stops the other at its next Ipopt iteration,
through a flag in shared memory that both Ipopt runs read in their intermediate
callbacks (``AvoidanceProblem.stop``). The helper sends Ipopt's answer back and the loop
loads it into its own model
(:meth:`~avoidopt.problem.AvoidanceProblem.adopt`), so the plan is checked and recorded
as if solved in the loop's process.

A thread would not do: CasADi's Ipopt 3.14.19 holds one process-wide lock around every
MUMPS call (``mumps_call_mutex``), which is most of a solve. The helper is a plain
subprocess (``python -m avoidopt.control._helper``) that talks pickles over its pipes, so
it also runs under a Dask worker or a daemonic pool process, which may not fork
children of their own. One helper per thread is kept for the next episodes; it compiles
each scenario once, exits when its pipe closes, and the environment
(``$AVOIDOPT_FRONTEND``, the cache folder) is the loop's.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import pickle
import select
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

_ROOT = Path(__file__).resolve().parents[2]
"""The folder that holds this ``avoidopt`` package: the helper imports the same."""

STOP_LOOP, STOP_HELPER = 0, 1
"""Entries of the shared flags: nonzero stops the loop's solve, or the helper's."""


@dataclass
class Answer:
    """What the helper sends back for one solve.

    Attributes:
        result: Ipopt's answer (:class:`~avoidopt.nlp.IpoptResult`), None if it failed.
        label: The guess's label as the problem set it (``reference``, ``turn+``).
        key: What the point solved belongs to
            (:attr:`~avoidopt.compiled.CompiledProblem.solve_key`).
        wall_s: Wall time of the solve in the helper (s).
        cpu_s: The helper's CPU time in it (s).
        error: Why the helper could not solve (empty when it did).
        held: The PV each slot of the helper's model held (``Slots.held``), None without
            slots: the loop's model holds the same before adopting the answer.
    """

    result: Any
    label: str
    key: str
    wall_s: float
    cpu_s: float
    error: str = ""
    held: tuple[str | None, ...] | None = None
    solution: Any = None
    """A start-up solve's whole :class:`~avoidopt.solution.Solution` (:meth:`SecondGuess.begin`)."""


class SecondGuess:
    """The helper process, its pipes and the shared stop flags."""

    def __init__(self) -> None:
        fd, self.path = tempfile.mkstemp(prefix="avoidopt-second-", suffix=".flags")
        os.write(fd, bytes(np.zeros(2, dtype=np.intc).nbytes))
        os.close(fd)
        self.flags = np.memmap(self.path, dtype=np.intc, mode="r+", shape=(2,))
        # this process's avoidopt, not one the working folder happens to hold (-P)
        path = os.pathsep.join(p for p in (str(_ROOT), os.environ.get("PYTHONPATH", "")) if p)
        self.proc = subprocess.Popen(
            [sys.executable, "-P", "-m", "avoidopt.control._helper", self.path],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env={**os.environ, "PYTHONPATH": path})
        self.loaded: str | None = None  # hash of the scenario the helper has compiled
        self.pending = False  # a solve whose answer has not been read
        self.background = False  # that solve is a start-up solve (:meth:`begin`)

    def load(self, scenario: Any, key: str, edits: tuple = ()) -> None:
        """Have the helper compile ``scenario`` with the PVs ``edits`` set, unless it has it.

        ``key``: what it is (the scenario's hash and the scene's key, with the edits).
        """
        self.drain()  # an answer still pending is an earlier episode's
        if self.loaded == key:
            return
        self._send(("load", scenario, tuple(edits)))
        reply = self._receive()
        if reply != "ready":
            raise RuntimeError(f"the second-guess process could not load the scenario: {reply}")
        self.loaded = key

    def start(self, x0: np.ndarray, u0: np.ndarray, t0_s: float, guess: Any, soft: bool,
              options: dict[str, Any]) -> None:
        """Start solving from ``guess`` (the soft problem if ``soft``); returns at once."""
        self.drain()
        self.flags[:] = 0
        self._send(("solve", x0, u0, t0_s, guess, soft, options))
        self.pending = True

    def begin(self, x0: np.ndarray, u0: np.ndarray, t0_s: float, guess: Any) -> None:
        """Start a start-up solve: the hard problem from ``guess`` without a deadline.

        The loop goes on with its cycles meanwhile and collects the answer (with its whole
        solution) when :meth:`arrived`; the answer does not stop the loop's solves.
        """
        self.drain()
        self.flags[:] = 0
        self._send(("startup", x0, u0, t0_s, guess, False, {}))
        self.pending = self.background = True

    def arrived(self) -> bool:
        """Whether the answer of the solve started last can be read without waiting."""
        assert self.proc.stdout is not None
        return self.pending and bool(select.select([self.proc.stdout], [], [], 0.0)[0])

    def stop(self) -> None:
        """Stop the helper's solve at its next iteration (its answer is read later)."""
        self.flags[STOP_HELPER] = 1

    def answer(self) -> Answer:
        """Wait for the helper's answer to the solve started last."""
        self.pending = self.background = False
        reply = self._receive()
        if not isinstance(reply, Answer):
            raise RuntimeError(f"the second-guess process sent {reply!r}")
        return reply

    def close(self) -> None:
        """End the helper (it exits when its input closes) and remove the flags' file."""
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            with contextlib.suppress(OSError):  # a helper that died mid-message
                self.proc.stdin.close()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if os.path.exists(self.path):
            os.unlink(self.path)

    def drain(self) -> None:
        """Wait for the answer of a solve that was stopped or left, and drop it."""
        if self.pending:
            self.drained()

    def drained(self) -> Answer:
        """Stop the solve started last and wait for its answer."""
        self.stop()
        return self.answer()

    def _send(self, message: tuple[Any, ...]) -> None:
        assert self.proc.stdin is not None
        pickle.dump(message, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        self.proc.stdin.flush()

    def _receive(self) -> Any:
        assert self.proc.stdout is not None
        try:
            return pickle.load(self.proc.stdout)
        except EOFError:
            raise RuntimeError("the second-guess process ended "
                               f"(exit code {self.proc.poll()})") from None


def cores() -> int:
    """Cores this process may run on (its CPU affinity where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def helpers_fit(episodes_at_once: int, cores_here: int) -> bool:
    """Whether ``cores_here`` cores give each episode running at once a core, and its helper one."""
    return cores_here >= 2 * max(int(episodes_at_once), 1)


def racing(settings: Any, episodes_at_once: int = 1, cores_here: int | None = None
           ) -> tuple[bool, str]:
    """Whether an episode races a second guess (``simulation.second_guess``), and why.

    ``auto`` races where the deadline is wall time and the machine has a core for each
    helper: at least two cores (``cores_here``, default :func:`cores`) per episode
    running at once on it (``episodes_at_once``: a campaign's workers on this machine).
    """
    mode = settings.second_guess
    if mode != "auto":
        return mode == "process", mode
    if settings.deadline != "wall":
        return False, f"auto: deadline {settings.deadline}, not wall time"
    have = cores_here or cores()
    at_once = max(int(episodes_at_once), 1)
    count = f"{have} core(s) for {at_once} episode(s) at once"
    if helpers_fit(at_once, have):
        return True, f"auto: {count}"
    return False, f"auto: only {count}"


_SHARED = threading.local()


def shared() -> SecondGuess:
    """This thread's helper, started on first use and kept for its next episodes.

    One per thread: a Dask worker may run two episodes at once in its threads, and a
    helper serves one solve at a time.
    """
    helper = getattr(_SHARED, "helper", None)
    if helper is None or helper.proc.poll() is not None:
        helper = _SHARED.helper = SecondGuess()
        atexit.register(helper.close)
    return helper


def serve(flags_path: str, inp: IO[bytes], out: IO[bytes]) -> None:
    """The helper's side: load scenarios and solve guesses until the loop has gone.

    That is, until its input closes or the loop stops reading the answers.
    """
    from avoidopt.problem import AvoidanceProblem

    flags = np.memmap(flags_path, dtype=np.intc, mode="r+", shape=(2,))
    problem: AvoidanceProblem | None = None
    held = contextlib.ExitStack()  # the loaded problem is this process's alone
    while True:
        try:
            message = pickle.load(inp)
        except EOFError:
            return
        reply: Any
        if message[0] == "load":
            try:
                held.close()
                problem = AvoidanceProblem(message[1])
                for pv in message[2]:  # edited from Python in the loop's process
                    problem.set_pv(pv)
                problem.wait_for_library()
                problem.soft_twin.wait_for_library()
                held.enter_context(problem.exclusive())
                problem.stop = problem.soft_twin.stop = flags[STOP_HELPER:STOP_HELPER + 1]
                reply = "ready"
            except Exception as exc:  # noqa: BLE001 - reported to the loop, which stops
                reply = f"{type(exc).__name__}: {exc}"
        else:
            kind, x0, u0, t0_s, guess, soft, options = message
            start, cpu = time.perf_counter(), time.process_time()
            try:
                assert problem is not None, "no scenario loaded"
                if soft:
                    sol = problem.solve_least_penetration(x0, u0, t0_s, guess, options)
                else:
                    sol = problem.solve(x0=x0, u0=u0, t0_s=t0_s, init=guess, options=options,
                                        soft_fallback=False)
                if sol.is_feasible and kind == "solve":  # a start-up plan stops nothing
                    flags[STOP_LOOP] = 1
                solved = problem.soft_twin if soft else problem
                reply = Answer(sol.ipopt, sol.init, solved.solve_key,
                               time.perf_counter() - start, time.process_time() - cpu,
                               held=None if solved.slots is None else solved.slots.held,
                               solution=sol if kind == "startup" else None)
            except Exception as exc:  # noqa: BLE001 - a failed attempt, not a crash
                reply = Answer(None, "", "", time.perf_counter() - start,
                               time.process_time() - cpu, f"{type(exc).__name__}: {exc}")
        try:
            pickle.dump(reply, out, protocol=pickle.HIGHEST_PROTOCOL)
            out.flush()
        except (BrokenPipeError, ConnectionResetError):
            return  # the loop has gone (ended or was stopped): nobody to answer
