"""The ``recorder`` node: records topics into a rosbag2 MCAP bag (ROS plumbing only).

Parameters (the interface ``lcsim run --record DIR`` uses):

``output`` (string)
    Bag folder ``.../NAME``; the file is ``NAME_0.mcap`` inside.
``topics`` (string array)
    Topics to record; empty records every topic discovered. ``/clock``, ``/diagnostics``,
    ``/parameter_events`` and ``/rosout`` are always recorded.
``scenario_yaml`` (string)
    The full scenario text, stored as MCAP metadata ``lcsim_scenario``.
``use_sim_time`` (bool)
    Log times follow ``/clock``.
``chunk_size`` (int), ``max_chunk_age`` (float s), ``discovery_period`` (float s)
    Writer chunk limits and how often the graph is scanned for new topics (steady clock).

``~/progress`` (std_msgs/Int64, published every ``discovery_period``): the header stamp [ns] up
to which every recorded topic of :data:`PACED` is written (-1 before the first message).

Subscriptions are raw (the serialized bytes go to the writer untouched), with the QoS adapted to
the publishers' offers as rosbag2 does, but keep-all: nothing is lost in this process. With the
lock-step plant's keep-all writers that is back-pressure: a recorder that falls behind stops the
loop until it caught up (reader budgets: :data:`PACED`, written as a Fast DDS XML profile before
``rclpy.init``; this sets ``FASTRTPS_DEFAULT_PROFILES_FILE`` for the recorder process). Drops
(real-time runs) are counted from the publication sequence numbers: ``metadata.yaml`` key
``lcsim_recording`` (:meth:`BagRecorder.drops`). SIGINT/SIGTERM finish the file (summary, index,
``metadata.yaml``).
"""

from __future__ import annotations

from friction_plant.lifecycle import run_node, stop_quietly_while_importing

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import importlib
import os
import struct
import sys
import tempfile
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from std_msgs.msg import Int64

from friction_plant.transport import take_raw
from lc_monitor.recording.writer import (
    DEFAULT_CHUNK_SIZE,
    BagRecorder,
    ReceptionSimClock,
    qos_profile,
)

_STAMP = struct.Struct("<iI")
ALWAYS = ("/clock", "/diagnostics", "/parameter_events", "/rosout")
# Subscribed at start-up, before any publisher is seen, so nothing published after discovery is
# lost to the scan period. (A node's declarations published before DDS matched it are lost
# anyway, as with rosbag2.) Not /clock: its publisher may be best effort, which a reliable
# request would not match. Offers as rclcpp/rclpy make them.
EARLY = {
    "/parameter_events": ("rcl_interfaces/msg/ParameterEvent",
                          qos_profile(depth=1000, reliability="reliable", durability="volatile")),
    "/rosout": ("rcl_interfaces/msg/Log",
                qos_profile(depth=1000, reliability="reliable", durability="transient_local",
                            lifespan_ns=10_000_000_000)),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray",
                     qos_profile(depth=10, reliability="reliable", durability="volatile")),
}
SUBSCRIPTION_DEPTH = 1000  # the depth stored for the early subscriptions' requests
# Zero loss: every subscription is reliable (when the offers are) and keep-all, so the DDS reader
# never overwrites a sample it has not handed to us; when its history is full it stops
# acknowledging, and a keep-all writer (the lock-step plant) blocks: the loop waits for the
# recorder. The budgets (Fast DDS resource limits, set by the XML profile written before
# rclpy.init) keep that bounded and ordered: a topic the lock-step loop paces (PACED, the plant's
# outputs) holds at most PACED_BUDGET samples here plus the plant's writer history (Fast DDS
# default 5000), so the loop stops at most ~6000 samples ahead of the recorder; every other topic
# (joint_commands, whose keep-last writer in the controller cannot wait, /diagnostics, ...) has
# OTHER_BUDGET > that, so it never fills first. Memory: budget x message size per topic.
PACED = ("/joint_states", "/friction_force", "/clock")
PACED_BUDGET = 1000
OTHER_BUDGET = 10000
PROFILES_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
DRAIN_MAX = 256  # messages taken per callback beyond the first (fairness between topics)


def _policy_name(value: Any) -> str:
    name = getattr(value, "name", str(value)).lower()
    return name


def _ns(duration: Any) -> int:
    return int(getattr(duration, "nanoseconds", 0))


def offered_qos(endpoint_qos: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile of a discovered publisher as rosbag2 stores it."""
    return qos_profile(
        history=_policy_name(endpoint_qos.history),
        depth=int(endpoint_qos.depth),
        reliability=_policy_name(endpoint_qos.reliability),
        durability=_policy_name(endpoint_qos.durability),
        deadline_ns=_ns(endpoint_qos.deadline),
        lifespan_ns=_ns(endpoint_qos.lifespan),
        liveliness=_policy_name(endpoint_qos.liveliness),
        liveliness_lease_duration_ns=_ns(endpoint_qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(endpoint_qos.avoid_ros_namespace_conventions),
    )


def request_qos(offers: list[QoSProfile]) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers)."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _limits(budget: int) -> str:
    return (f"<topic><historyQos><kind>KEEP_ALL</kind></historyQos><resourceLimitsQos>"
            f"<max_samples>{budget}</max_samples><max_instances>1</max_instances>"
            f"<max_samples_per_instance>{budget}</max_samples_per_instance>"
            f"<allocated_samples>100</allocated_samples></resourceLimitsQos></topic>")


def reader_profiles_xml() -> str:
    """Fast DDS XML profiles with the recorder's reader budgets (see :data:`PACED`).

    rmw_fastrtps starts a reader's QoS from the profile named after its topic (else the default
    profile) and overrides only the ROS QoS policies, so the resource limits stay.
    """
    ns = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
    body = "".join(f'<data_reader profile_name="{t}">{_limits(PACED_BUDGET)}</data_reader>'
                   for t in PACED)
    default = (f'<data_reader profile_name="lcsim_recorder_default" is_default_profile="true">'
               f"{_limits(OTHER_BUDGET)}</data_reader>")
    return (f'<?xml version="1.0" encoding="UTF-8" ?><profiles xmlns="{ns}">{default}{body}'
            "</profiles>")


def use_reader_profiles(folder: Path) -> Path:
    """Write :func:`reader_profiles_xml` into ``folder`` and point Fast DDS at it.

    Must run before ``rclpy.init`` (Fast DDS reads the file once, at its first participant).
    """
    path = folder / "fastdds-recorder.xml"
    path.write_text(reader_profiles_xml())
    for name in PROFILES_ENV:
        os.environ[name] = str(path)
    return path


def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``."""
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


class RecorderNode(Node):
    """Discover topics and write every message received to a :class:`BagRecorder`."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.declare_parameter("output", "", ParameterDescriptor(
            description="bag folder; the file is NAME_0.mcap inside"))
        # dynamic typing: an empty list from a parameter file has no string-array type.
        self.declare_parameter("topics", [""], ParameterDescriptor(
            dynamic_typing=True, description="topics to record; empty = all"))
        self.declare_parameter("scenario_yaml", "", ParameterDescriptor(
            description="scenario text stored as MCAP metadata lcsim_scenario"))
        self.declare_parameter("chunk_size", DEFAULT_CHUNK_SIZE, ParameterDescriptor(
            description="MCAP chunk size limit [bytes]"))
        self.declare_parameter("max_chunk_age", 1.0, ParameterDescriptor(
            description="write the open chunk when older than this [s, wall clock]"))
        self.declare_parameter("discovery_period", 0.2, ParameterDescriptor(
            description="graph scan period for new topics [s, steady clock]"))
        output = str(self.get_parameter("output").value)
        if not output:
            raise ValueError("parameter output is required (bag folder), got output=''")
        topics = self.get_parameter("topics").value
        if isinstance(topics, str):
            topics = [t.strip() for t in topics.split(",")]
        wanted = [str(t) for t in (topics or []) if t]
        self._wanted = None if not wanted else {
            t if t.startswith("/") else "/" + t for t in wanted} | set(ALWAYS)
        scenario = str(self.get_parameter("scenario_yaml").value) or None
        self.recorder = BagRecorder(
            output,
            chunk_size=int(self.get_parameter("chunk_size").value),
            max_chunk_age=float(self.get_parameter("max_chunk_age").value),
            scenario_yaml=scenario,
        )
        self._subs: dict[str, Any] = {}
        self._stamps: dict[str, int] = {}
        self._pub_progress = self.create_publisher(Int64, "~/progress", 10)
        clock = self.get_clock()
        self._now_ns = lambda: clock.now().nanoseconds
        # Under sim time: log times from the /clock receptions, by each message's reception time.
        sim = bool(self.get_parameter("use_sim_time").value)
        self._sim_clock = ReceptionSimClock() if sim else None
        self._clock_sub: Any = None
        self._clock_cb: Any = None
        # Steady clock: under use_sim_time a ROS-time timer would not fire before /clock.
        self._scan_timer = self.create_timer(
            float(self.get_parameter("discovery_period").value), self._discover,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        for name, (type_name, offer) in EARLY.items():
            self._subscribe(name, type_name, [offer],
                            QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=SUBSCRIPTION_DEPTH,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.VOLATILE))
        self._discover()
        self.get_logger().info(f"recording into {self.recorder.mcap_path}")

    def _discover(self) -> None:
        self._publish_progress()
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or not types:
                continue
            if self._wanted is not None and name not in self._wanted:
                continue
            # Not our own ~/progress (nor our own /rosout ... alone).
            infos = [i for i in self.get_publishers_info_by_topic(name)
                     if i.node_name != self.get_name()]
            if not infos:
                continue  # rosbag2 too waits for a publisher (it needs the offered QoS)
            type_name = types[0]
            try:
                cls = message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"cannot record {name}: type {type_name} unknown")
                self._subs[name] = None
                continue
            offers = [i.qos_profile for i in infos]
            self._subscribe(name, type_name, [offered_qos(q) for q in offers],
                            request_qos(offers), cls)
            self.get_logger().debug(f"recording {name} [{type_name}]")

    def _subscribe(self, name: str, type_name: str, offers: list[dict[str, Any]],
                   qos: QoSProfile, cls: Any = None) -> None:
        cls = message_class(type_name) if cls is None else cls
        cid = self.recorder.add_topic(name, type_name, offers)
        is_clock = name == "/clock" and type_name == "rosgraph_msgs/msg/Clock"
        write = self.recorder.make_callback(
            cid, self._now_ns, sim_clock=self._sim_clock, is_clock=is_clock,
            before=None if is_clock else self._drain_clock)
        holder: list[Any] = []
        if name in PACED:
            write = self._tracking(name, write)

        # One executor wake-up per message costs more than writing it; drain whatever else is
        # already queued on this subscription in the same callback.
        def callback(data: bytes, info: Any, write: Any = write, holder: list = holder) -> None:
            write(data, info)
            sub = holder[0]
            for _ in range(DRAIN_MAX):
                more = take_raw(sub)
                if more is None:
                    break
                write(more[0], more[1])

        # rclpy's stub types the callback as (msg) -> None; it also accepts (msg, MessageInfo)
        sub = self.create_subscription(cls, name, callback, qos, raw=True)  # type: ignore[arg-type]
        holder.append(sub)
        self._subs[name] = sub
        if is_clock:
            self._clock_sub, self._clock_cb = sub, write

    def _tracking(self, name: str, write: Any) -> Any:
        """``write`` that also keeps the stamp of the last message of ``name`` (progress)."""
        stamps = self._stamps
        stamps[name] = -1
        unpack = _STAMP.unpack_from

        def tracked(data: bytes, info: Any) -> None:
            write(data, info)
            if len(data) >= 12 and data[1] == 1:  # little-endian CDR: stamp first after header
                sec, nsec = unpack(data, 4)
                stamps[name] = sec * 1_000_000_000 + nsec

        return tracked

    def _publish_progress(self) -> None:
        # The stamp up to which every paced topic is written: `lcsim run` waits for the final
        # one before it stops the nodes (the plant's unacknowledged samples die with it).
        if self._stamps:
            self._pub_progress.publish(Int64(data=min(self._stamps.values())))

    def _drain_clock(self) -> None:
        """Write every /clock message already received, so sim-time lookups are complete."""
        sub = self._clock_sub
        if sub is None:
            return
        for _ in range(DRAIN_MAX):
            more = take_raw(sub)
            if more is None:
                break
            self._clock_cb(more[0], more[1])

    def finish(self) -> None:
        """Finish the bag (idempotent)."""
        meta = self.recorder.close()
        # stderr, not the ROS logger: the context is already shut down after a signal.
        print(f"recorder: wrote {meta['message_count']} messages to {self.recorder.folder}",
              file=sys.stderr)


def main(args: list[str] | None = None) -> None:
    """Console entry point ``recorder``."""
    profiles = tempfile.TemporaryDirectory(prefix="lcsim-recorder-")
    try:
        use_reader_profiles(Path(profiles.name))
        # No KeyboardInterrupt inside a write: it could land between a message's write and
        # its count (metadata.yaml then said one message less than the file held).
        run_node("recorder", args, RecorderNode, rclpy.spin, cleanup=RecorderNode.finish,
                 interrupt_callbacks=False)
    finally:
        profiles.cleanup()



if __name__ == "__main__":
    main()
