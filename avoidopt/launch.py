"""The ``avoidopt`` console script: the command line, with the verifier started first.

For ``avoidopt solve`` the verifier's second process (:mod:`avoidopt.verify.service`) is
started before the command line's own imports, so that its imports (cvxpy) run beside
them and beside the solve.
"""

from __future__ import annotations

import sys


def main() -> None:
    """Console-script entry point (:func:`avoidopt.cli.main`)."""
    if sys.argv[1:2] == ["solve"]:
        from avoidopt.verify import service

        service.start_early()
    from avoidopt._deps import cyipopt_without_scipy

    cyipopt_without_scipy()  # this process never calls cyipopt.minimize_ipopt
    from avoidopt.cli import main as cli_main

    cli_main()
