"""``lcsim param get|set|list NODE ...``: a node's parameters, like ``ros2 param`` (pure rclpy)."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import positive_float

NAME = "param"
HELP = "get, set or list a running node's parameters (like ros2 param; no ros2cli needed)"

EXIT_REJECTED = 1
"""The node refused the value (its reason is printed)."""


def add_ros_arguments(parser: argparse.ArgumentParser) -> None:
    """``--domain-id`` and ``--timeout``, shared by ``lcsim param`` and ``lcsim echo``."""
    parser.add_argument("--domain-id", type=int, default=None, metavar="ID",
                        help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID, else 0; "
                        "to reach an `lcsim run`, start it with --domain-id)")
    parser.add_argument("--timeout", type=positive_float, default=5.0, metavar="S",
                        help="seconds to wait for the node or topic to appear and answer "
                        "(default 5)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim param``."""
    parser.add_argument("verb", choices=("get", "set", "list"), metavar="get|set|list",
                        help="what to do")
    parser.add_argument("node", metavar="NODE", help="node name, e.g. /pid or /arm1/plant")
    parser.add_argument("name", metavar="NAME", nargs="?", default=None,
                        help="parameter name (get, set), e.g. p or elbow.p")
    parser.add_argument("value", metavar="VALUE", nargs="?", default=None,
                        help="new value (set), read as YAML like ros2 param set: 5.0 double, "
                        "5 integer (sent as 5.0 when the node declared a double), true, "
                        "[1.0, 2.0], text")
    add_ros_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim param``."""
    from lc_monitor.app.errors import CliError

    if args.verb == "list" and args.name is not None:
        raise CliError(f"param list takes only NODE, got also {args.name!r}")
    if args.verb == "get" and (args.name is None or args.value is not None):
        raise CliError("param get takes NODE NAME")
    if args.verb == "set" and (args.name is None or args.value is None):
        raise CliError("param set takes NODE NAME VALUE")
    from lc_monitor.app import ros_tools as rt

    value = rt.parse_value(args.value) if args.verb == "set" else None
    with rt.Graph(args.domain_id) as g:
        try:
            if args.verb == "list":
                for name in rt.list_parameters(g, args.node, args.timeout):
                    print(f"  {name}")
                return 0
            if args.verb == "get":
                got = rt.get_parameters(g, args.node, [args.name], args.timeout)[args.name]
                if got is None:
                    raise CliError(f"node {args.node} has no parameter {args.name!r}"
                                   " (lcsim param list NODE lists them)")
                print(rt.format_value(got))
                return 0
            ok, reason, sent = rt.set_parameter(g, args.node, args.name, value, args.timeout)
        except (rt.NodeNotFound, TimeoutError) as err:
            raise CliError(str(err)) from None
    if not ok:
        print(f"lcsim param: {args.node} rejected {args.name}={rt.format_value(sent)}: "
              f"{reason or 'no reason given'}", file=sys.stderr)
        return EXIT_REJECTED
    print(f"set {args.name} = {rt.format_value(sent)} on {args.node}")
    return 0
