"""``lcsim replay BAG``: republish a recorded bag with ``/clock``, like ``ros2 bag play``."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import positive_float

NAME = "replay"
HELP = "republish a recorded bag (serialized, recorded types) with /clock, like ros2 bag play"


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim replay``."""
    parser.add_argument("bag", metavar="BAG", help="bag folder (with metadata.yaml) or .mcap file")
    parser.add_argument("--rate", type=positive_float, default=1.0, metavar="R",
                        help="playback speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument("--topics", nargs="+", default=None, metavar="T",
                        help="replay only these topics")
    parser.add_argument("--delay", type=_non_negative, default=0.5, metavar="S",
                        help="seconds to wait for subscribers before the first message "
                             "(default 0.5)")
    parser.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="S",
                        help="wait up to S seconds until every topic has a subscriber, then "
                             "--delay (default 0: do not wait)")
    parser.add_argument("--recover", action="store_true",
                        help="replay a truncated recording up to its last complete chunk")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim replay`` (Ctrl-C stops it)."""
    from lc_monitor.recording.reader import open_bag

    bag = open_bag(args.bag, recover=args.recover)  # bad bags fail before ROS starts
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from lc_monitor.recording.replay import replay

    # Keep Python's SIGINT handling: Ctrl-C interrupts the sleep between messages at once and
    # the dispatcher turns it into exit 130 (no spinning executor to stop here).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        stats = replay(bag, rate=args.rate, loop=args.loop, topics=args.topics,
                       delay=args.delay, wait_for_subscribers=args.wait_for_subscribers)
    finally:
        rclpy.try_shutdown()
    print(f"replayed {stats.messages} messages (+{stats.clock_messages} /clock) in "
          f"{stats.wall_time:.2f} s", file=sys.stderr)
    return 0
