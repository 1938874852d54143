"""What a solve may use (issue 48): a memory limit checked before Ipopt, and signals that
end the process while Ipopt runs."""

from __future__ import annotations

import resource
import signal
import subprocess
import sys

from typer.testing import CliRunner

from avoidopt import limits
from avoidopt.cli import app


def test_a_memory_limit_too_low_for_ipopt_is_one_line_naming_memory(monkeypatch, tmp_path):
    """Before, ``ulimit -v 700000`` left the main thread spinning in OpenBLAS's allocator
    inside MUMPS, printing nothing and deaf to SIGTERM."""
    held = limits._address_space_bytes()
    assert held is not None
    monkeypatch.setattr(resource, "getrlimit", lambda which: (held + (32 << 20),
                                                               resource.RLIM_INFINITY))
    res = CliRunner().invoke(app, ["solve", "hemisphere", "-o", str(tmp_path / "out")])
    assert res.exit_code == 3
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert any(line.startswith("out of memory: the memory limit (ulimit -v)") for line in lines)
    assert "Traceback" not in res.output and not (tmp_path / "out" / "result.json").exists()


def test_without_a_limit_nothing_is_refused(monkeypatch):
    monkeypatch.setattr(resource, "getrlimit", lambda which: (resource.RLIM_INFINITY,) * 2)
    limits.check_memory(10**9)


def test_sigterm_ends_the_process_while_ipopt_runs_whatever_the_handler():
    """While Ipopt runs the CLI's signals are the system's default: a main thread stuck in
    C (where no Python handler runs) still ends. Outside, the CLI's own handler is back."""
    code = ("import os, signal, sys, time\n"
            "from avoidopt.cli import install_signals, _terminate\n"
            "from avoidopt.limits import ipopt_running\n"
            "install_signals()\n"
            "with ipopt_running():\n"
            "    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL\n"
            "    print('in', flush=True)\n"
            "    time.sleep(30)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "in"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == -signal.SIGTERM  # ended by the signal itself
    after = subprocess.run([sys.executable, "-c",
                            "import signal\nfrom avoidopt.cli import install_signals, "
                            "_terminate\nfrom avoidopt.limits import ipopt_running\n"
                            "install_signals()\nwith ipopt_running():\n    pass\n"
                            "assert signal.getsignal(signal.SIGTERM) is _terminate\n"],
                           capture_output=True, text=True, timeout=60)
    assert after.returncode == 0, after.stderr


def test_a_limit_too_low_to_load_is_one_line_before_anything_loads(tmp_path):
    """``ulimit -v 700000``: OpenBLAS could not start its threads as scipy loaded and raised
    SIGINT on itself ('interrupted', exit 130)."""
    code = ("import resource\n"
            "resource.setrlimit(resource.RLIMIT_AS, (600 << 20, resource.RLIM_INFINITY))\n"
            "import sys\nsys.argv = ['avoidopt', 'validate', 'hemisphere']\n"
            "from avoidopt.cli import main\nmain()\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 3, res.stderr
    assert res.stderr.strip().splitlines() == [
        "out of memory: the memory limit (ulimit -v) of 600 MiB is below the 768 MiB "
        "avoidopt's numerical libraries reserve as they load: raise the limit"]
