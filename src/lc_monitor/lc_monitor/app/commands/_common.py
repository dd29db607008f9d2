"""Argument helpers shared by sub-commands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from lc_monitor.params import json_safe

if TYPE_CHECKING:
    from lc_monitor.scenario import Scenario, ScenarioFile


CYCLE_MARGIN = 0.05
"""Relative difference of amplitude or period above which a model's predicted cycle is said to
disagree with the measured one (``lcsim identify``'s check, ``lcsim analyze --scenario``)."""


def add_scenario_arguments(parser: argparse.ArgumentParser, *, duration: bool = True) -> None:
    """Add ``--scenario``, ``--set`` and (optionally) ``--duration``."""
    parser.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="a shipped scenario name (`lcsim scenarios` lists them: paper, paper-lugre, arm, "
        "textbook-saturation, ...) or a path to a scenario file (ROS 2 parameters-file format)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one value, e.g. --set pid.p=5 --set friction.F_s=1.2 (repeatable)",
    )
    if duration:
        parser.add_argument(
            "--duration", type=positive_float, default=None, metavar="S",
            help="simulated seconds (default: the scenario's lcsim.duration)",
        )


def add_joint_argument(parser: argparse.ArgumentParser, *, every: bool = False) -> None:
    """Add ``--joint NAME``: which joint of a multi-joint scenario (``plant.joints``) to use."""
    default = ("default: every joint, one after the other" if every else
               "required for a multi-joint scenario")
    parser.add_argument("--joint", metavar="NAME", default=None,
                        help="the joint of a multi-joint scenario whose loop to compute "
                        f"({default})")


def load_file(args: argparse.Namespace) -> ScenarioFile:
    """The scenario file of ``--scenario`` with ``--set`` (every joint's loop)."""
    from lc_monitor.scenario import load_scenario_file

    return load_scenario_file(args.scenario, args.overrides)


def load_loop(args: argparse.Namespace) -> Scenario:
    """The one loop ``--scenario``, ``--set`` and ``--joint`` name.

    Raises
    ------
    CliError
        A multi-joint scenario without ``--joint`` (one line listing its joints).
    ValueError
        A bad scenario, or a ``--joint`` it does not have (listing them).
    """
    from lc_monitor.app.errors import CliError

    sf = load_file(args)
    if args.joint is None and sf.multi_joint:
        raise CliError(f"scenario {sf.name} has {len(sf.joints)} joints "
                       f"({', '.join(sf.joints)}): choose one with --joint NAME")
    return sf.joint(args.joint)


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``>= low`` (else one line naming the value)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text}")
        return value

    return parse


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(json_safe(obj), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def fmt(value: Any, unit: str = "", digits: int = 5) -> str:
    """Format a number for the human-readable summaries."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}g}{(' ' + unit) if unit else ''}"
    return f"{value}{(' ' + unit) if unit else ''}"


def console(pipe_width: int = 120, **kwargs: Any) -> Any:
    """A rich console on stdout: a terminal's width, else ``pipe_width`` columns (a log or a
    pipe would get 80, which wraps the tables' cells into many lines)."""
    from rich.console import Console

    kwargs.setdefault("highlight", False)
    return Console(file=sys.stdout, width=None if sys.stdout.isatty() else pipe_width, **kwargs)
