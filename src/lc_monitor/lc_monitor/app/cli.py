"""The ``lcsim`` command line: one entry point, one module per sub-command.

Each sub-command lives in :mod:`lc_monitor.app.commands` as a module exposing ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Errors a user can fix (bad scenario, bad value,
bad file) are raised as :class:`CliError` (or ``ValueError``) and end the program with exit code 2
and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from lc_monitor.app.errors import CliError

# Order is the order shown by ``lcsim --help``.
COMMANDS: tuple[str, ...] = (
    "demo",
    "simulate",
    "predict",
    "orbit",
    "tune",
    "report",
    "run",
    "analyze",
    "identify",
    "replay",
    "bench",
)




def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="lcsim",
        description="Friction-induced limit cycles in servo loops: predict, simulate, run, "
        "analyse.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"lc_monitor.app.commands.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lcsim`` and return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (CliError, ValueError, FileNotFoundError) as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        print(f"lcsim {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lcsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
