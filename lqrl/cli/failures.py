"""How the command line ends: exit statuses, one-line errors, and SIGTERM as an interrupt.

=======  ==============================================================
status   meaning
=======  ==============================================================
0        success
1        a run failed: an :class:`~lqrl.errors.LqrlError` that is also a
         :class:`RuntimeError` (a plant or solver error, a lost Dask
         cluster, results that could not be written -- the message says
         where they are), or an :class:`OSError`
2        bad input (an :class:`~lqrl.errors.LqrlError` naming the
         parameter, or an argparse error)
130      interrupted with Ctrl-C (SIGINT)
143      terminated (SIGTERM); handled like Ctrl-C: whatever was already
         written (finished runs, checkpoints) stays on disk
=======  ==============================================================
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from lqrl.errors import LqrlError, RunFailedError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_TERMINATED",
           "RunFailedError", "Terminated", "exit_status", "sigterm_as_interrupt"]

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM.

    A :class:`KeyboardInterrupt`, so every cleanup written for Ctrl-C (cancelled
    runs, stopped workers, temporary files removed) runs for it too.
    """


def exit_status(exc: BaseException) -> int:
    """The exit status of a command that raised ``exc``."""
    if isinstance(exc, Terminated):
        return EXIT_TERMINATED
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, LqrlError) and isinstance(exc, RuntimeError):
        return EXIT_FAILED    # PlantError, SolverError, RunFailedError, a cluster's failure
    if isinstance(exc, LqrlError):
        return EXIT_BAD_INPUT
    return EXIT_FAILED


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while the block runs (main thread only)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: Callable | int | None = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def report(command: str, exc: BaseException) -> int:
    """Print the one-line message of ``exc`` for ``lqrl command`` and return the status."""
    status = exit_status(exc)
    if isinstance(exc, Terminated):
        line = "terminated (SIGTERM); results written so far are kept"
    elif isinstance(exc, KeyboardInterrupt):
        line = "interrupted"
    elif isinstance(exc, OSError) and not isinstance(exc, LqrlError):
        where = f" ({exc.filename})" if exc.filename else ""
        line = f"error: {exc.strerror or exc}{where}"
    else:
        line = "error: " + " ".join(str(exc).split())
    print(f"lqrl {command}: {line}", file=sys.stderr)
    return status
