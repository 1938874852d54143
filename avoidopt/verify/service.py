"""The certificate of a record computed in a second process, started ahead of the solve.

A fresh ``avoidopt solve`` spends most of its time importing: cvxpy for the verifier
(about 0.8 s here with cvxpy 1.9.4, which no longer imports ``scipy.stats``), and
Pyomo, CasADi and cyipopt for the optimiser. :class:`Certifier` starts
``python -m avoidopt.verify.service`` at once; that process imports the verifier while
this one imports the optimiser and solves, then reads one record (JSON) on its standard
input and writes :func:`~avoidopt.verify.certify`'s certificate (JSON) on its standard
output. The second process never imports the optimiser (:data:`OPTIMISER_MODULES`), so
the certificate it computes shares not even a process with the plan it checks. It
imports this process's avoidopt, not one in the working folder (``python -P``, this
package's folder first on ``PYTHONPATH``), and says which.

``avoidopt solve`` starts it first thing (:func:`start_early`, from
:mod:`avoidopt.launch`), before the command line's own imports; :func:`claim` hands it out.

Nothing is lost when the second process cannot answer (it failed to start, died, timed
out, wrote something unreadable, imported the optimiser or another avoidopt): the
certificate is computed here instead, the same function on the same record, and
:attr:`Certifier.note` says why.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

TIMEOUT_S = 300.0
"""How long (s) the second process may take to import and certify before this one does."""

_VERIFY = Path(__file__).resolve().parent
"""This ``avoidopt.verify`` package's folder: the second process must report the same."""
_ROOT = _VERIFY.parents[1]
"""The folder that holds this ``avoidopt`` package: the second process imports the same."""

OPTIMISER_MODULES = ("avoidopt.ocp", "avoidopt.nlp", "avoidopt.problem", "casadi",
                     "cyipopt", "pyomo.environ")
"""Modules the second process must not have imported (it reports any it has)."""


class Certifier:
    """A verifier in a second process, importing while this one solves.

    Use as a context manager (the process is ended on leaving) and call it once, with the
    record, as :func:`~avoidopt.verify.certify` is called.
    """

    def __init__(self) -> None:
        self.note = ""
        """Why the certificate was computed in this process (empty: it was not)."""
        # this process's avoidopt, not one the working folder happens to hold (-P)
        path = os.pathsep.join(p for p in (str(_ROOT), os.environ.get("PYTHONPATH", "")) if p)
        try:
            self._proc: subprocess.Popen[bytes] | None = subprocess.Popen(
                [sys.executable, "-P", "-m", "avoidopt.verify.service"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                env={**os.environ, "PYTHONPATH": path})
        except OSError as exc:
            self._proc, self.note = None, f"second process did not start ({exc})"

    @property
    def process(self) -> str:
        """Which process computes the certificate: ``second``, or ``same`` after a failure."""
        return "same" if self.note else "second"

    def __enter__(self) -> Certifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the second process if it still runs."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._proc = None

    def __call__(self, record: dict[str, Any], tol: float | None = None) -> dict[str, Any]:
        """The certificate of ``record``: from the second process, else from this one.

        ``tol``: the gauge tolerance (default :data:`~avoidopt.verify.gauge.GAUGE_TOL`).
        """
        cert = self._remote(record, tol) if self._proc is not None else None
        if cert is None:
            from avoidopt.verify import certify

            return certify(record) if tol is None else certify(record, tol)
        return cert

    def _remote(self, record: dict[str, Any], tol: float | None) -> dict[str, Any] | None:
        proc, self._proc = self._proc, None
        assert proc is not None
        try:
            out, err = proc.communicate(json.dumps({"record": record, "tol": tol}).encode(),
                                        timeout=TIMEOUT_S)
        except (subprocess.TimeoutExpired, OSError) as exc:  # too slow, or died before reading
            proc.kill()
            proc.wait()
            self.note = (f"second process took over {TIMEOUT_S:g} s"
                         if isinstance(exc, subprocess.TimeoutExpired)
                         else f"second process gone ({exc})")
            return None
        if proc.returncode != 0:
            tail = err.decode(errors="replace").strip().splitlines()[-1:] or [""]
            self.note = f"second process exited {proc.returncode} ({tail[0][:200]})"
            return None
        try:
            answer = json.loads(out)
            cert, imported = answer["certificate"], answer["optimiser_modules"]
            package = answer["package"]
        except (ValueError, KeyError, TypeError) as exc:
            self.note = f"second process answered unreadably ({exc})"
            return None
        if package != str(_VERIFY):
            self.note = f"second process ran another avoidopt ({package})"
            return None
        if imported:
            self.note = f"second process imported the optimiser ({', '.join(imported)})"
            return None
        return cert


_EARLY: list[Certifier] = []


def start_early() -> None:
    """Start a :class:`Certifier` now, for :func:`claim` to hand out later."""
    if not _EARLY:
        _EARLY.append(Certifier())


def claim() -> Certifier:
    """The certifier :func:`start_early` started, else a new one."""
    return _EARLY.pop() if _EARLY else Certifier()


def discard() -> None:
    """End an early certifier nobody claimed (help, bad input)."""
    while _EARLY:
        _EARLY.pop().close()


def main() -> int:
    """Import the verifier, read ``{"record", "tol"}`` on stdin, write the certificate."""
    from avoidopt.verify import certify  # imports cvxpy: the reason this process exists

    request = json.loads(sys.stdin.buffer.read())
    tol = request["tol"]  # null: the verifier's default (the asking process imports no gauge)
    cert = certify(request["record"]) if tol is None else certify(request["record"], float(tol))
    imported = [m for m in OPTIMISER_MODULES if m in sys.modules]
    package = str(Path(sys.modules["avoidopt.verify"].__file__).resolve().parent)
    sys.stdout.write(json.dumps({"certificate": cert, "optimiser_modules": imported,
                                 "package": package}))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    code = main()
    # the answer is out: end without tearing down cvxpy and scipy (0.2-0.3 s), for which
    # the waiting process would wait
    os._exit(code)
