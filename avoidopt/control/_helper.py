"""The second-guess helper process: ``python -m avoidopt.control._helper FLAGS``.

See :mod:`avoidopt.control.second`. A module of its own, so that ``-m`` does not run
a second copy of the module whose classes the loop unpickles.
"""

import contextlib
import os
import signal
import sys

from avoidopt.control.second import serve

if __name__ == "__main__":
    # Ctrl-C reaches the whole process group: the loop stops and closes the pipes, and
    # the helper ends on that, without a KeyboardInterrupt of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the answers get the pipe; anything else written to stdout (a library's print) goes
    # to stderr instead of into the pickles
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    serve(sys.argv[1], sys.stdin.buffer, answers)
    with contextlib.suppress(OSError):  # a pipe the loop closed: nothing left to flush
        answers.close()
