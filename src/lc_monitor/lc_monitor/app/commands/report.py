"""``lcsim report``: the paper-audit HTML report of a scenario (figures as PNG beside it)."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import add_joint_argument, add_scenario_arguments, load_loop

NAME = "report"
HELP = "write an HTML report (paper audit: DF vs exact orbit vs simulation, figures 2-5)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim report``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser)
    parser.add_argument(
        "--out", metavar="DIR", default=None,
        help="output folder (default: report-<scenario>); index.html and PNGs go there",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim report``."""
    from lc_monitor.app.report import build_report

    scenario = load_loop(args)
    out = args.out or f"report-{scenario.name.replace('/', '-')}"  # arm/elbow: report-arm-elbow
    rep = build_report(scenario, out)
    sys.stdout.write(f"report written to {rep.index} ({len(rep.figures)} figures, "
                     f"{rep.wall_time:.1f} s)\n")
    for n in rep.notes:
        sys.stdout.write(f"  note: {n}\n")
    return 0
