"""``lcsim replay BAG``: republish a recorded bag with ``/clock``, like ``ros2 bag play``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from lc_monitor.app.commands._common import positive_float

NAME = "replay"
HELP = "republish a recorded bag (serialized, recorded types) with /clock, like ros2 bag play"

LINE_PERIOD = 5.0
"""Seconds between two progress lines when stderr is not a terminal."""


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
        with _progress(args.loop) as show:
            stats = replay(bag, rate=args.rate, loop=args.loop, topics=args.topics,
                           delay=args.delay, wait_for_subscribers=args.wait_for_subscribers,
                           progress=show)
    finally:
        rclpy.try_shutdown()
    _summary(stats, args.bag)
    return 130 if stats.interrupted else 0


@contextmanager
def _progress(loop: bool) -> Iterator[Callable[[Any], None]]:
    """A progress callback: a rich bar on a terminal, else a line every few seconds."""
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:
        last = [-LINE_PERIOD]

        def line(stats: Any) -> None:
            now = time.monotonic()
            if now - last[0] >= LINE_PERIOD:
                last[0] = now
                console.print(f"lcsim replay: {_where(stats, loop)}, {stats.messages} messages, "
                              f"{stats.wall_time:.1f} s wall", highlight=False, soft_wrap=True)

        yield line
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("replay"), BarColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=console, transient=True) as bar:
        task = bar.add_task("", total=None)

        def update(stats: Any) -> None:
            total = stats.total_bag_time or None
            done = stats.bag_time % total if (loop and total) else stats.bag_time
            bar.update(task, total=total, completed=done,
                       description=f"{_where(stats, loop)}, {stats.messages} messages")

        yield update


def _where(stats: Any, loop: bool) -> str:
    pass_ = f" (pass {stats.loops + 1})" if loop else ""
    return f"{stats.bag_time:.1f}/{stats.total_bag_time:.1f} s of the bag{pass_}"


def _summary(stats: Any, bag: str) -> None:
    """Topics and their message counts, duration, achieved rate (stdout)."""
    w = sys.stdout.write
    state = "interrupted" if stats.interrupted else "done"
    loops = f", {stats.loops} passes" if stats.loops > 1 else ""
    w(f"replay of {bag} {state}: {stats.messages} messages on {len(stats.per_topic)} topics "
      f"(+{stats.clock_messages} /clock), {stats.bag_time:.3f} s of recorded time in "
      f"{stats.wall_time:.3f} s wall{loops}\n")
    rate = stats.achieved_rate
    msg_rate = stats.messages / stats.wall_time if stats.wall_time > 0 else float("nan")
    w(f"  rate {rate:.3g}x recorded time, {msg_rate:.0f} messages/s\n")
    width = max((len(t) for t in stats.per_topic), default=0)
    for topic, n in sorted(stats.per_topic.items()):
        w(f"  {topic:<{width}}  {n}\n")
    for topic in stats.skipped_topics:
        w(f"  {topic:<{width}}  skipped (type not installed)\n")
