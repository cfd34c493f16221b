"""The ``lqrl`` command line.

Each subcommand lives in its own module ``lqrl/cli/<name>_cmd.py`` with
``add_parser(subparsers)`` (which sets ``run`` as the parser default) and
``run(args) -> int``; modules are discovered by that name pattern.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import signal
import sys
from collections.abc import Sequence
from types import ModuleType

from lqrl.cli.failures import report, sigterm_as_interrupt
from lqrl.errors import LqrlError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _commands() -> list[ModuleType]:
    """Every ``lqrl/cli/*_cmd.py`` module, in name order."""
    import lqrl.cli as package

    names = sorted(m.name for m in pkgutil.iter_modules(package.__path__)
                   if m.name.endswith("_cmd"))
    return [importlib.import_module(f"lqrl.cli.{name}") for name in names]


def build_parser() -> argparse.ArgumentParser:
    """The full ``lqrl`` argument parser."""
    from lqrl import __version__

    parser = _Parser(prog="lqrl", description="LQR design meets reinforcement learning: "
                     "online LSPI with monotone policies (Busoniu et al., AQTR 2010).")
    parser.add_argument("--version", action="version", version=f"lqrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _commands():
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lqrl`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        with sigterm_as_interrupt():
            return int(args.run(args) or 0)
    except BrokenPipeError:
        # the reader of our output went away (``lqrl lqr | head``): not an error of ours;
        # point stdout at /dev/null so Python's exit flush does not complain again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except (LqrlError, OSError, KeyboardInterrupt) as exc:
        # the statuses are in lqrl.cli.failures: bad input 2, a failed run 1, Ctrl-C 130,
        # SIGTERM 143
        return report(args.command, exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
