"""Argument helpers shared by sub-commands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any


def add_scenario_arguments(parser: argparse.ArgumentParser, *, duration: bool = True) -> None:
    """Add ``--scenario``, ``--set`` and (optionally) ``--duration``."""
    parser.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="a shipped scenario name (paper, paper-lugre, canudas1995, coulomb-pid, ...) "
        "or a path to a scenario file (ROS 2 parameters-file format)",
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


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def json_safe(obj: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars by Python ones, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str | bytes):
        try:
            obj = obj.item()
        except (ValueError, TypeError):
            pass
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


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
