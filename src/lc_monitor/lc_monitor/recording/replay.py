"""Replay a bag onto a live ROS graph, like ``ros2 bag play --clock``.

Every recorded topic is republished with its recorded type, serialized (the stored CDR bytes go
out untouched), at the recorded pace scaled by ``rate``; ``/clock`` is published from the log
times (sim time in our bags) before each message that advances it, so nodes with
``use_sim_time`` follow the recording. A recorded ``/clock`` is not republished as such (one
publisher of ``/clock`` only). The schedule is pure (:func:`schedule`); rclpy is imported only
when a player is built.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from lc_monitor.recording.reader import Bag, BagMessage, BagTopic

CLOCK = "/clock"


def wall_offset(log_time_ns: int, start_ns: int, rate: float) -> float:
    """Seconds after the start of playback at which a message logged at ``log_time_ns`` is due.

    Raises
    ------
    ValueError
        For a rate that is not finite and > 0.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be finite and > 0, got rate={rate}")
    return max(0, log_time_ns - start_ns) * 1e-9 / rate


def schedule(
    messages: Iterable[BagMessage], start_ns: int, rate: float,
) -> Iterator[tuple[float, BagMessage]]:
    """``(due seconds after start, message)`` for messages in log-time order."""
    for m in messages:
        yield wall_offset(m.log_time_ns, start_ns, rate), m


PROGRESS_PERIOD = 0.5
"""Wall seconds between two ``progress`` calls of :func:`replay` (at most)."""


@dataclass
class ReplayStats:
    """What a replay did (and, while it runs, has done so far)."""

    messages: int = 0
    clock_messages: int = 0
    loops: int = 0
    wall_time: float = 0.0
    skipped_topics: tuple[str, ...] = ()
    per_topic: dict[str, int] = field(default_factory=dict)
    """Messages published per topic (bounded: one entry per replayed topic)."""
    bag_time: float = 0.0
    """Recorded (log) time played, s, summed over loops."""
    total_bag_time: float = 0.0
    """Log-time span of the bag, s (one pass; the progress bar's end)."""
    interrupted: bool = False
    """Ctrl-C stopped it (the stats are what was published until then)."""

    @property
    def achieved_rate(self) -> float:
        """Recorded seconds played per wall second (NaN before any wall time)."""
        return self.bag_time / self.wall_time if self.wall_time > 0 else math.nan


def _qos_from_recorded(profiles: Sequence[dict[str, Any]]) -> Any:
    """Publisher QoS from the recorded offers (rosbag2: the common profile, default history)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = True
    latched = False
    if profiles:
        rel = {str(p.get("reliability", "reliable")) for p in profiles}
        dur = {str(p.get("durability", "volatile")) for p in profiles}
        if len(rel) == 1 and len(dur) == 1:
            reliable = rel != {"best_effort"}
            latched = dur == {"transient_local"}
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _message_class(type_name: str) -> Any:
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


def replay(
    bag: Bag,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: Sequence[str] | None = None,
    delay: float = 0.5,
    log: Callable[[str], None] | None = None,
    max_loops: int | None = None,
    wait_for_subscribers: float = 0.0,
    progress: Callable[[ReplayStats], None] | None = None,
) -> ReplayStats:
    """Publish the bag's messages (rclpy must be initialised by the caller).

    Parameters
    ----------
    bag
        From :func:`lc_monitor.recording.reader.open_bag`.
    rate
        Playback speed factor (> 0; 2 = twice as fast).
    loop
        Start again at the end (until interrupted, or ``max_loops`` passes).
    topics
        Only these topics (default: all).
    delay
        Seconds to wait after creating the publishers, so subscribers can match.
    log
        Where to report skipped topics (default: stderr).
    max_loops
        With ``loop``: stop after this many passes (None: never).
    wait_for_subscribers
        Up to this many seconds, wait until every publisher has a matched subscriber before
        ``delay`` starts (0: do not wait).
    progress
        Called with the running stats (``wall_time``, ``bag_time`` up to date) at most every
        :data:`PROGRESS_PERIOD` wall seconds while messages are published, and once at the end.

    Returns
    -------
    ReplayStats

    Raises
    ------
    ValueError
        Bad rate or delay, or a requested topic not in the bag.
    """
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    wall_offset(0, 0, rate)  # validates rate
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay must be finite and >= 0, got delay={delay}")
    if not (math.isfinite(wait_for_subscribers) and wait_for_subscribers >= 0):
        raise ValueError("wait_for_subscribers must be finite and >= 0, got "
                         f"wait_for_subscribers={wait_for_subscribers}")
    say = log or (lambda s: print(s, file=sys.stderr))
    chosen: list[BagTopic] = []
    if topics:
        for name in topics:
            chosen.append(bag.require_topic(name if name.startswith("/") else "/" + name))
    else:
        chosen = list(bag.topics.values())
    node = Node("lcsim_replay")
    stats = ReplayStats()
    try:
        pubs: dict[str, Any] = {}
        skipped = []
        for t in chosen:
            if t.name == CLOCK:
                continue
            try:
                cls = _message_class(t.type)
            except (ImportError, AttributeError, ValueError):
                skipped.append(t.name)
                say(f"lcsim replay: skipping {t.name}: message type {t.type!r} not installed")
                continue
            pubs[t.name] = node.create_publisher(cls, t.name,
                                                 _qos_from_recorded(t.offered_qos_profiles))
        stats.skipped_topics = tuple(skipped)
        clock_pub = node.create_publisher(Clock, CLOCK, 10)
        if bag.start_ns is None:
            return stats
        end = time.monotonic() + wait_for_subscribers
        while time.monotonic() < end and any(
                p.get_subscription_count() == 0 for p in [*pubs.values(), clock_pub]):
            time.sleep(0.05)
        time.sleep(delay)
        clock = Clock()
        stats.per_topic = dict.fromkeys(pubs, 0)
        stats.total_bag_time = max(0, (bag.end_ns or bag.start_ns) - bag.start_ns) * 1e-9
        t0 = time.monotonic()
        next_report = t0 + PROGRESS_PERIOD
        played = 0.0  # bag time of the loops already finished
        last_clock = -1
        try:
            while True:
                last_clock = -1
                start = time.monotonic()
                for due, m in schedule(bag.messages(list(pubs) or None), bag.start_ns, rate):
                    pub = pubs.get(m.topic)
                    if pub is None:
                        continue
                    now = time.monotonic()
                    wait = start + due - now
                    if wait > 0:
                        time.sleep(wait)
                        now += wait
                    if progress is not None and now >= next_report:
                        stats.wall_time = now - t0
                        stats.bag_time = played + (m.log_time_ns - bag.start_ns) * 1e-9
                        progress(stats)
                        next_report = now + PROGRESS_PERIOD
                    if m.log_time_ns > last_clock:
                        clock.clock.sec, clock.clock.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                        clock_pub.publish(clock)
                        stats.clock_messages += 1
                        last_clock = m.log_time_ns
                    pub.publish(m.data)  # serialized: rclpy sends the bytes as they are
                    stats.messages += 1
                    stats.per_topic[m.topic] += 1
                if last_clock >= 0:
                    played += (last_clock - bag.start_ns) * 1e-9
                stats.bag_time = played
                stats.loops += 1
                if not loop or (max_loops is not None and stats.loops >= max_loops):
                    break
        except KeyboardInterrupt:  # the summary still says what was published
            stats.interrupted = True
            if last_clock >= 0:
                stats.bag_time = played + (last_clock - bag.start_ns) * 1e-9
        stats.wall_time = time.monotonic() - t0
        if progress is not None:
            progress(stats)
        if stats.interrupted:
            return stats
        # Do not destroy publishers with samples in flight: reliable readers would lose the tail.
        from rclpy.duration import Duration

        for pub in [*pubs.values(), clock_pub]:
            pub.wait_for_all_acked(Duration(seconds=2.0))
        return stats
    finally:
        node.destroy_node()
