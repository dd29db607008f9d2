"""The ``lcsim`` command line: one entry point, one module per sub-command.

Each sub-command lives in :mod:`lc_monitor.app.commands` as a module exposing ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Errors a user can fix (bad scenario, bad value,
bad file) are raised as :class:`CliError` (or ``ValueError``) and end the program with exit code 2
and one line on stderr, never a traceback. A bad option or command prints the usage of the
sub-command it was given to, one line naming it and, when one is close, ``did you mean ...?``.
Output paths (``--plot``, ``--out``, ``--report``, ``--record``, ``--log-dir``) are checked before
any work starts.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from lc_monitor.app.errors import CliError
from lc_monitor.params import did_you_mean

# The commands, in the order ``lcsim --help`` shows; each is a module of
# lc_monitor.app.commands of its name, except where MODULES says otherwise.
COMMANDS: tuple[str, ...] = (
    "scenarios",
    "demo",
    "simulate",
    "predict",
    "orbit",
    "continue",
    "tune",
    "report",
    "run",
    "analyze",
    "identify",
    "map",
    "replay",
    "param",
    "echo",
    "bench",
)

# ``continue`` is a Python keyword: its module is ``continuation``.
MODULES: dict[str, str] = {"continue": "continuation"}

# One example per command, shown at the end of its --help (kept here, beside the dispatcher, so
# that the command modules keep only their arguments and their work).
EXAMPLES: dict[str, tuple[str, ...]] = {
    "scenarios": ("lcsim scenarios", "lcsim scenarios --json"),
    "demo": ("lcsim demo --no-plot",),
    "simulate": ("lcsim simulate --scenario paper --duration 60 --plot paper.png",
                 "lcsim simulate --scenario arm --joint elbow --set pid.elbow.p=5"),
    "predict": ("lcsim predict --scenario paper-lugre",
                "lcsim predict --scenario textbook-saturation --plot nyquist.png"),
    "orbit": ("lcsim orbit --scenario paper --check",),
    "continue": ("lcsim continue --scenario canudas1995 --param pid.i --to 22 --plot b.png",
                 "lcsim continue --scenario paper-lugre --param pid.d --to 0.1 --json"),
    "tune": ("lcsim tune --scenario paper-lugre --keep phase-margin",
             "lcsim tune --scenario canudas1995 --keep crossover --no-remedies --json"),
    "report": ("lcsim report --scenario paper --out report-paper",),
    "run": ("lcsim run --scenario paper --duration 20 --record bags/paper",),
    "analyze": ("lcsim analyze bags/paper --report report-bag",),
    "identify": ("lcsim identify bags/paper --out identified.yaml",),
    "map": ("lcsim map --scenario canudas1995 --vary pid.i=0:12:7 --out map-i",
            "lcsim map --scenario canudas1995 --vary pid.i=1:12:4 --vary pid.d=2:20:4 "
            "--scheduler tcp://10.0.0.5:8786",
            "lcsim map --scenario paper-lugre --vary pid.d=0:1:5 --vary pid.i=2:6:5 "
            "--boundary continuation --out map-d"),
    "replay": ("lcsim replay bags/paper --rate 2 --topics /joint_states",),
    "param": ("lcsim param list /pid", "lcsim param get /pid p",
              "lcsim param set /pid p 5.0     # like: ros2 param set /pid p 5.0"),
    "echo": ("lcsim echo /diagnostics --once     # like: ros2 topic echo --once /diagnostics",
             "lcsim echo /joint_states --count 3"),
    "bench": ("lcsim bench measure df",),
}

# Options that name something the command writes: (dest, kind). Checked before the command runs,
# so a typo in a folder fails in a second, not after a 200 s run.
OUTPUTS: dict[str, tuple[tuple[str, str], ...]] = {
    "simulate": (("plot", "file"),),
    "predict": (("plot", "file"),),
    "report": (("out", "folder"),),
    "run": (("record", "folder"), ("log_dir", "folder")),
    "analyze": (("report", "folder"),),
    "identify": (("out", "file"), ("report", "folder")),
    "continue": (("plot", "file"),),
    "map": (("out", "folder"),),
}


def version() -> str:
    """``lcsim``'s version: lc_monitor's installed package metadata (from its setup.py)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("lc_monitor")
    except PackageNotFoundError:
        return "unknown (lc_monitor is not installed: make build)"


def _hint(word: str, choices: Sequence[str]) -> str:
    hint = did_you_mean(word, choices)
    return f" ({hint})" if hint else ""


_INVALID_CHOICE = re.compile(r"invalid choice: '(.*?)' \(choose from (.*)\)")


class _Parser(argparse.ArgumentParser):
    """argparse with suggestions on bad options and choices, and no abbreviations.

    Abbreviations are off so that a script's ``--dur`` never changes meaning when an option
    ``--durable`` is added; a prefix is suggested instead.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def _option_strings(self) -> list[str]:
        return [s for a in self._actions for s in a.option_strings if s.startswith("--")]

    def error(self, message: str) -> NoReturn:
        """Print the usage, one line with a suggestion when one is close, exit 2."""
        m = _INVALID_CHOICE.search(message)
        if m:
            choices = re.findall(r"'(.*?)'", m.group(2))
            message += _hint(m.group(1), choices)
        elif message.startswith("unrecognized arguments: "):
            options = self._option_strings()
            for token in message.removeprefix("unrecognized arguments: ").split():
                if token.startswith("--"):
                    hint = _hint(token.split("=", 1)[0], options)
                    if hint:
                        message += hint
                        break
        super().error(message)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = _Parser(
        prog="lcsim",
        description="Friction-induced limit cycles in servo loops: predict, simulate, run, "
        "analyse.",
        epilog="examples:\n  lcsim scenarios\n  lcsim simulate --scenario paper\n"
        "  lcsim COMMAND --help     (every command has examples)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"lcsim {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    commands: dict[str, argparse.ArgumentParser] = {}
    for name in COMMANDS:
        module = importlib.import_module(f"lc_monitor.app.commands.{MODULES.get(name, name)}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        examples = "examples:\n" + "".join(f"  {e}\n" for e in EXAMPLES[name])
        p.epilog = f"{p.epilog}\n{examples}" if p.epilog else examples
        p.set_defaults(_run=module.run)
        commands[name] = p
    parser.set_defaults(_commands=commands)
    return parser


def command_options() -> dict[str, list[tuple[str, str]]]:
    """Every command's arguments as ``(spelling, help)``, in ``--help`` order.

    The spelling is what a user types: ``--plot FILE``, ``--json``, ``BAG``; help texts have
    argparse's ``%(default)s`` expanded. ``tools/cli_reference.py`` writes the README's options
    list from this, and a test checks the README names every option.
    """
    commands = build_parser().get_default("_commands")
    out: dict[str, list[tuple[str, str]]] = {}
    for name, p in commands.items():
        fmt = p._get_formatter()  # argparse's own spelling of each argument, as in --help
        rows = []
        for action in p._actions:
            if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
                continue
            if action.option_strings:
                spelling = ", ".join(action.option_strings)
                if action.nargs != 0:
                    spelling += " " + fmt._format_args(action, action.dest.upper())
            else:
                spelling = fmt._format_args(action, action.dest.upper())
            text = (action.help or "") % {"default": action.default, "prog": p.prog}
            rows.append((spelling, " ".join(text.split())))
        out[name] = rows
    return out


def _probe(folder: Path) -> str | None:
    """Why nothing can be written into ``folder`` (None: a file was created there)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return None
    except OSError as err:
        return err.strerror or type(err).__name__


def check_output(option: str, value: str, kind: str) -> None:
    """Refuse an output path that cannot be written, before the work starts.

    A ``file`` needs an existing, writable folder; a ``folder`` is created with its parents by
    the command, so the nearest existing ancestor must be a writable folder.

    Raises
    ------
    CliError
        One line naming the option and the path.
    """
    path = Path(value)
    bad = f"{option} {value}"
    if kind == "file":
        if path.is_dir():
            raise CliError(f"{bad}: is a folder, not a file")
        parent = path.parent
        if not parent.is_dir():
            what = "is not a folder" if parent.exists() else "does not exist"
            raise CliError(f"{bad}: folder {parent} {what}")
        why = _probe(parent)
        if why:
            raise CliError(f"{bad}: cannot write into {parent}: {why}")
        return
    if path.exists() and not path.is_dir():
        raise CliError(f"{bad}: exists and is not a folder")
    ancestor = path.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise CliError(f"{bad}: {ancestor} is not a folder")
    why = _probe(ancestor)
    if why:
        raise CliError(f"{bad}: cannot write into {ancestor}: {why}")


def _check_outputs(args: argparse.Namespace) -> None:
    for dest, kind in OUTPUTS.get(args.command, ()):
        value = getattr(args, dest, None)
        if value:
            check_output("--" + dest.replace("_", "-"), os.fspath(value), kind)


def _refuse_unknown_options(parser: argparse.ArgumentParser, argv: list[str]) -> None:
    """An unknown ``--option`` of the sub-command is the error, before argparse reports the
    required ones it then misses (``--scnario paper`` would say "--scenario is required")."""
    commands = parser.get_default("_commands")
    name = next((a for a in argv if not a.startswith("-")), None)
    if name not in commands:
        return
    sub = commands[name]
    known = {s for a in sub._actions for s in a.option_strings}
    for token in argv[argv.index(name) + 1:]:
        if token == "--":
            return
        if token.startswith("--") and token.split("=", 1)[0] not in known:
            sub.error(f"unrecognized arguments: {token}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lcsim`` and return its exit code."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    _refuse_unknown_options(parser, argv)
    args, extras = parser.parse_known_args(argv)
    if extras:  # reported by the sub-command's parser: its usage, its options' suggestions
        args._commands[args.command].error(f"unrecognized arguments: {' '.join(extras)}")
    try:
        _check_outputs(args)
        return int(args._run(args) or 0)
    except (CliError, ValueError) as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        print(f"lcsim {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lcsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as err:
        if err.filename is not None:  # a path the user gave: say which, without the Errno
            msg = f"{err.filename}: {err.strerror}"
        elif isinstance(err, FileNotFoundError) and str(err).strip():
            msg = str(err).strip().splitlines()[0]  # raised with our own message
        else:
            raise
        print(f"lcsim {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
