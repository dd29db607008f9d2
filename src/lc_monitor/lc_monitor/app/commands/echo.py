"""``lcsim echo TOPIC``: print a topic's messages as YAML, like ``ros2 topic echo`` (pure rclpy)."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import int_at_least
from lc_monitor.app.commands.param import add_ros_arguments

NAME = "echo"
HELP = "print a topic's messages as YAML documents (like ros2 topic echo; no ros2cli needed)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim echo``."""
    parser.add_argument("topic", metavar="TOPIC", help="topic name, e.g. /diagnostics")
    parser.add_argument("--once", action="store_true", help="print one message, then exit")
    parser.add_argument("--count", type=int_at_least(1), default=None, metavar="N",
                        help="print N messages, then exit (default: until Ctrl-C)")
    add_ros_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim echo`` (the topic must have a publisher within ``--timeout``)."""
    from lc_monitor.app import ros_tools as rt
    from lc_monitor.app.errors import CliError

    if args.once and args.count not in (None, 1):
        raise CliError(f"--once and --count {args.count} contradict each other")
    count = 1 if args.once else args.count
    with rt.Graph(args.domain_id) as g:
        try:
            rt.echo(g, args.topic, count=count, timeout=args.timeout, out=sys.stdout)
        except rt.NodeNotFound as err:
            raise CliError(str(err)) from None
    return 0
