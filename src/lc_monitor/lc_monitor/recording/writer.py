"""rosbag2-compatible MCAP bag writer (the recorder's core; no rclpy).

A bag is a folder ``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml``, laid out as
``ros2 bag record -s mcap`` (Jazzy) writes it:

* MCAP profile ``ros2``; one schema per message type with encoding ``ros2msg`` holding the full
  definition text (the type's ``.msg`` plus its dependencies in ``====``/``MSG:`` blocks, the text
  rosbag2's message-definition cache builds); one channel per topic with message encoding ``cdr``
  and the channel metadata ``offered_qos_profiles`` (YAML) and ``topic_type_hash`` (RIHS01).
* Chunked, zstd-compressed, with message indexes, chunk indexes, statistics and summary offsets;
  chunk CRCs, the data-section CRC and the summary CRC (every byte but the data end record's
  opcode and length is covered by one; the reader checks those two by position and value).
* ``metadata.yaml`` also holds our drop accounting, top-level key ``lcsim_recording`` beside
  rosbag2's (:meth:`BagRecorder.drops`).
* A metadata record ``rosbag2`` (``serialized_metadata``) and ``metadata.yaml`` (version 9) written
  on :meth:`BagRecorder.close`; the scenario text, when given, as metadata record
  ``lcsim_scenario`` (key ``scenario_yaml``) at the start of the file.

Payloads are written as given (CDR bytes from ``rclpy.serialization`` or a raw subscription); the
writer never decodes them. Memory is bounded by the chunk size: the open chunk is kept in memory
and written out when it exceeds ``chunk_size`` bytes or is older than ``max_chunk_age`` seconds
(wall clock); only one small index entry per finished chunk is kept until the end. The file is
written unbuffered, so after a SIGKILL every finished chunk is on disk and readable
(:func:`lc_monitor.recording.reader.open_bag` with ``recover=True``).
"""

from __future__ import annotations

import bisect
import json
import os
import re
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, IndexType, Writer

from lc_monitor.recording.format import DROPS_KEY, SCENARIO_KEY, SCENARIO_METADATA

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_QOS",
    "DROPS_KEY",
    "BagRecorder",
    "ReceptionSimClock",
    "TopicInfo",
    "clock_payload_ns",
    "find_interface_file",
    "message_definition",
    "qos_profile",
    "type_description_hash",
]

# rosbag2_storage_mcap's default (mcap C++ writer): 768 KiB chunks, zstd.
DEFAULT_CHUNK_SIZE = 768 * 1024
ROS_DISTRO = "jazzy"
LIBRARY = "lcsim recorder 0.1.0 (mcap python)"
# rmw's RMW_DURATION_INFINITE as rosbag2 writes it ({sec, nsec}).
INFINITE_NS = 9_223_372_036_854_775_807
_DELIMITER = "=" * 80 + "\n"
# The regex rosbag2's message-definition cache uses to find field types in a .msg text.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string"
    .split()
)
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")


def _duration(ns: int) -> dict[str, int]:
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def qos_profile(
    *,
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = INFINITE_NS,
    lifespan_ns: int = INFINITE_NS,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = INFINITE_NS,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One QoS profile as rosbag2 (metadata version 9) serialises it.

    Parameters
    ----------
    history, reliability, durability, liveliness
        Policy names as rmw prints them (``keep_last``, ``reliable``, ``transient_local``,
        ``automatic``, ``unknown``, ...).
    depth
        History depth (0 when the offer does not say, as discovery reports it).
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns
        Durations in integer nanoseconds (default: infinite).
    avoid_ros_namespace_conventions
        As in rmw.

    Returns
    -------
    dict
        ``{history, depth, reliability, durability, deadline{sec,nsec}, lifespan{sec,nsec},
        liveliness, liveliness_lease_duration{sec,nsec}, avoid_ros_namespace_conventions}``.

    Raises
    ------
    ValueError
        For a negative depth or duration.
    """
    if depth < 0:
        raise ValueError(f"depth must be >= 0, got depth={depth}")
    for name, value in (
        ("deadline_ns", deadline_ns),
        ("lifespan_ns", lifespan_ns),
        ("liveliness_lease_duration_ns", liveliness_lease_duration_ns),
    ):
        if value < 0:
            raise ValueError(f"{name} must be >= 0, got {name}={value}")
    return {
        "history": str(history),
        "depth": int(depth),
        "reliability": str(reliability),
        "durability": str(durability),
        "deadline": _duration(deadline_ns),
        "lifespan": _duration(lifespan_ns),
        "liveliness": str(liveliness),
        "liveliness_lease_duration": _duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


DEFAULT_QOS: dict[str, Any] = qos_profile()


def _prefixes() -> list[Path]:
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    return out


def find_interface_file(type_name: str, suffix: str) -> Path | None:
    """Locate ``share/<pkg>/<msg|srv>/<Type><suffix>`` on ``AMENT_PREFIX_PATH`` (and the venv).

    Parameters
    ----------
    type_name
        ``pkg/msg/Type`` or ``pkg/Type``.
    suffix
        ``.msg`` or ``.json``.

    Returns
    -------
    Path or None
        The first file found, None when there is none or the name is not a type name.
    """
    m = _TYPE_NAME.match(type_name)
    if m is None:
        return None
    pkg, sub, name = m.group(1), m.group(2) or "msg", m.group(3)
    for prefix in _prefixes():
        path = prefix / "share" / pkg / sub / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition text rosbag2 stores for a type.

    The type's ``.msg`` text, then for every dependency not yet included (in sorted order, depth
    first) a line of 80 ``=``, ``MSG: <name as written in the field>`` and its text.

    Parameters
    ----------
    type_name
        ``pkg/msg/Type``.

    Returns
    -------
    str
        The definition, or ``""`` when the type's ``.msg`` is not installed (rosbag2 then also
        stores an empty definition).

    Examples
    --------
    >>> message_definition("std_msgs/msg/Float64").endswith("float64 data\\n")
    True
    """
    seen: set[str] = set()

    def load(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"definition of {type_name} nests too deep")
        path = find_interface_file(name, ".msg")
        if path is None:
            raise LookupError(name)
        text = path.read_text()
        pkg = name.split("/", 1)[0]
        deps: set[str] = set()
        for m in _FIELD_TYPE.finditer(text):
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            deps.add(t if "/" in t else f"{pkg}/{t}")
        out = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + _DELIMITER + f"MSG: {dep}\n" + load(dep, depth - 1)
        return out

    try:
        return load(type_name, 50)
    except (LookupError, RecursionError):
        return ""


def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash of a type from its installed ``.json`` type description.

    Parameters
    ----------
    type_name
        ``pkg/msg/Type``.

    Returns
    -------
    str
        ``RIHS01_<64 hex>``, or ``""`` when the description is not installed.
    """
    path = find_interface_file(type_name, ".json")
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text()).get("type_hashes", [])
    except (OSError, ValueError):
        return ""
    full = type_name if "/msg/" in type_name else type_name.replace("/", "/msg/", 1)
    for entry in hashes:
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


@dataclass
class TopicInfo:
    """A recorded topic: what ``metadata.yaml`` lists for it."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    channel_id: int = 0
    message_count: int = 0


class _Unbuffered:
    """File stream for the mcap writer: every write goes straight to the OS.

    The writer only writes whole records (and whole chunks), so this costs a few system calls per
    chunk, and a SIGKILL cannot lose a chunk the writer has finished.
    """

    def __init__(self, path: Path) -> None:
        self._f = open(path, "xb", buffering=0)  # closed in close()
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:  # raw writes may be partial
            n = self._f.write(view)
            if n is None:
                continue
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


class BagRecorder:
    """Write a rosbag2 MCAP bag folder from serialized messages.

    Parameters
    ----------
    folder
        The bag folder ``.../NAME``; it must not exist or be empty. The file is
        ``NAME_0.mcap`` inside.
    chunk_size
        Uncompressed chunk size limit in bytes (> 0); bounds the memory held.
    compression
        ``"zstd"``, ``"lz4"`` or ``"none"``.
    max_chunk_age
        Finish the open chunk when its first message was added more than this many wall-clock
        seconds ago (> 0, or ``inf``), so a killed recorder loses at most this much.
    scenario_yaml
        The scenario text to store as metadata record ``lcsim_scenario``; None stores nothing.
    custom_data
        ``custom_data`` of ``metadata.yaml`` (str -> str).

    Raises
    ------
    ValueError
        For a bad parameter or a folder that exists and is not empty.

    Examples
    --------
    >>> import tempfile
    >>> from rclpy.serialization import serialize_message
    >>> from std_msgs.msg import Float64
    >>> tmp = Path(tempfile.mkdtemp())
    >>> with BagRecorder(tmp / "run") as rec:
    ...     cid = rec.add_topic("/x", "std_msgs/msg/Float64")
    ...     rec.write(cid, serialize_message(Float64(data=1.5)), log_time_ns=1_000)
    >>> sorted(p.name for p in (tmp / "run").iterdir())
    ['metadata.yaml', 'run_0.mcap']
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        max_chunk_age: float = 1.0,
        scenario_yaml: str | None = None,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f"chunk_size must be a positive integer, got chunk_size={chunk_size}")
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f"compression must be one of {sorted(kinds)}, got "
                             f"compression={compression!r}")
        if not max_chunk_age > 0:
            raise ValueError(f"max_chunk_age must be > 0, got max_chunk_age={max_chunk_age}")
        self.folder = Path(folder)
        if self.folder.name in ("", ".", ".."):
            raise ValueError(f"output must name a bag folder, got output={str(folder)!r}")
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            raise ValueError(f"output {str(self.folder)!r} exists and is not an empty folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.folder.name}_0.mcap"
        self.mcap_path = self.folder / self.file_name
        self.metadata_path = self.folder / "metadata.yaml"
        self._custom_data = dict(custom_data or {})
        self._stream = _Unbuffered(self.mcap_path)
        self._writer = Writer(
            self._stream,  # type: ignore[arg-type]
            chunk_size=chunk_size,
            compression=kinds[compression],
            index_types=IndexType.ALL,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            # The data-section CRC (DataEnd) covers what the chunk CRCs do not: chunk headers
            # and message indexes (zlib.crc32 over the bytes written, ~1 GB/s).
            enable_data_crcs=True,
        )
        self._writer.start(profile="ros2", library=LIBRARY)
        if scenario_yaml is not None:
            self._writer.add_metadata(SCENARIO_METADATA, {SCENARIO_KEY: str(scenario_yaml)})
        self._topics: dict[str, TopicInfo] = {}
        self._by_channel: list[TopicInfo | None] = [None]  # channel ids start at 1
        self._schemas: dict[str, int] = {}
        self._counts: list[int] = [0]
        # Drop accounting: per channel the last publication sequence number seen (0 = none yet)
        # and the messages missing between consecutive ones; None once it went backwards
        # (several publishers interleave their numbers: not countable).
        self._last_seq: list[int] = [0]
        self._dropped: list[int | None] = [0]
        self._missed_start: list[int] = [0]  # first sequence number received - 1
        self._start = -1
        self._end = -1
        self._max_age_s = float(max_chunk_age)
        self._chunk_open_since: float | None = None
        self._closed = False
        self._lock = threading.Lock()
        self.message_count = 0

    # -- topics ---------------------------------------------------------------------------------
    @property
    def topics(self) -> Mapping[str, TopicInfo]:
        """Topics added so far, by name."""
        return self._topics

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Sequence[Mapping[str, Any]] | None = None,
        *,
        definition: str | None = None,
        type_hash: str | None = None,
        serialization_format: str = "cdr",
    ) -> int:
        """Register a topic (one MCAP channel; one schema per type) and return its channel id.

        Parameters
        ----------
        name
            Fully qualified topic name (``/joint_states``).
        type_name
            ``pkg/msg/Type``.
        offered_qos_profiles
            The publishers' offered QoS as :func:`qos_profile` dicts (default: none known).
        definition, type_hash
            Override the ``ros2msg`` text / RIHS01 hash found in the installed interfaces.
        serialization_format
            Channel message encoding (``cdr``).

        Returns
        -------
        int
            The channel id to pass to :meth:`write`. Adding a topic twice returns the same id.

        Raises
        ------
        ValueError
            For an empty or relative topic name, a malformed type name, or a topic already added
            with another type.
        """
        self._check_open()
        if not name.startswith("/") or len(name) < 2:
            raise ValueError(f"topic name must be absolute, got name={name!r}")
        if _TYPE_NAME.match(type_name) is None:
            raise ValueError(f"type_name must look like pkg/msg/Type, got type_name={type_name!r}")
        if name in self._topics:
            old = self._topics[name]
            if old.type != type_name:
                raise ValueError(f"topic {name} already recorded as {old.type}, got "
                                 f"type_name={type_name!r}")
            return old.channel_id
        qos = [dict(q) for q in (offered_qos_profiles or [])]
        thash = type_description_hash(type_name) if type_hash is None else type_hash
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = message_definition(type_name) if definition is None else definition
            schema_id = self._writer.register_schema(type_name, "ros2msg", text.encode())
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding=serialization_format,
            schema_id=schema_id,
            metadata={
                "offered_qos_profiles": _dump_qos(qos),
                "topic_type_hash": thash,
            },
        )
        info = TopicInfo(name, type_name, qos, thash, serialization_format, channel_id)
        self._topics[name] = info
        while len(self._by_channel) <= channel_id:
            self._by_channel.append(None)
            self._counts.append(0)
            self._last_seq.append(0)
            self._dropped.append(0)
            self._missed_start.append(0)
        self._by_channel[channel_id] = info
        return channel_id

    # -- the hot path ---------------------------------------------------------------------------
    def write(
        self,
        channel_id: int,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized message (O(1); a chunk is written out when full or old).

        Parameters
        ----------
        channel_id
            From :meth:`add_topic`.
        data
            The CDR bytes, written as they are.
        log_time_ns
            Receive time in integer nanoseconds (sim time when the run uses it).
        publish_time_ns
            Send time in integer nanoseconds (default: ``log_time_ns``).
        sequence
            Publisher sequence number (stored modulo 2**32; > 0 also counts drops: a jump
            from ``n`` to ``n + 1 + d`` is ``d`` messages the publisher sent and we never got,
            see :meth:`drops`).

        Raises
        ------
        ValueError
            For an unknown channel id or a negative time.
        """
        # close() takes the same lock: a message written from another thread while it counts
        # would be in the file but not in metadata.yaml.
        with self._lock:
            self._write(channel_id, data, log_time_ns, publish_time_ns, sequence)

    def _write(self, channel_id: int, data: bytes, log_time_ns: int,
               publish_time_ns: int | None, sequence: int) -> None:
        if self._closed:
            raise ValueError("write on a closed BagRecorder")
        if not 0 < channel_id < len(self._counts) or log_time_ns < 0:
            if log_time_ns < 0:
                raise ValueError(f"log_time_ns must be >= 0, got log_time_ns={log_time_ns}")
            raise ValueError(f"unknown channel_id={channel_id}")
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        self._writer.add_message(channel_id, log_time_ns, data, pub, sequence & 0xFFFFFFFF)
        if sequence > 0:
            last = self._last_seq[channel_id]
            if sequence > last + 1 and last > 0:
                dropped = self._dropped[channel_id]
                if dropped is not None:
                    self._dropped[channel_id] = dropped + sequence - last - 1
            elif last == 0:
                self._missed_start[channel_id] = sequence - 1
            elif sequence <= last:
                self._dropped[channel_id] = None
            self._last_seq[channel_id] = sequence
        self._counts[channel_id] += 1
        self.message_count += 1
        if self._start < 0 or log_time_ns < self._start:
            self._start = log_time_ns
        if log_time_ns > self._end:
            self._end = log_time_ns
        # Age limit: a cheap clock read per message; flush() finishes the open chunk.
        now = time.monotonic()
        since = self._chunk_open_since
        if since is None:
            self._chunk_open_since = now
        elif now - since > self._max_age_s:
            self._writer.flush()
            self._chunk_open_since = None

    def make_callback(
        self,
        channel_id: int,
        now_ns: Callable[[], int],
        *,
        sim_clock: ReceptionSimClock | None = None,
        is_clock: bool = False,
        before: Callable[[], None] | None = None,
    ) -> Callable[..., None]:
        """A subscription callback ``cb(data, info)`` writing to ``channel_id``.

        This is exactly what the recorder node subscribes with (raw bytes, rclpy's message-info
        dict with ``source_timestamp``, ``received_timestamp`` and
        ``publication_sequence_number``).

        Parameters
        ----------
        channel_id
            From :meth:`add_topic`.
        now_ns
            The node clock in integer nanoseconds: the log time without ``sim_clock``.
        sim_clock
            Under ``use_sim_time``: the log time is the sim time at the message's DDS reception
            (``received_timestamp``), looked up in the ``/clock`` receptions, so it does not
            depend on the order the executor happens to run the callbacks in.
        is_clock
            This is the ``/clock`` subscription: feed ``sim_clock`` with its messages.
        before
            Called first (the node drains ``/clock`` there, so the lookup sees every clock
            received before the message).

        Returns
        -------
        callable
            The callback.
        """
        write = self.write

        if sim_clock is None:
            # The common case, kept to one clock read and one call (this is the hot path).
            # Two required arguments: rclpy then passes the message-info dict too.
            def callback(data: bytes, info: Mapping[str, Any] | None) -> None:
                t = now_ns()
                if info is None:
                    write(channel_id, data, t, t, 0)
                else:
                    write(channel_id, data, t, info.get("source_timestamp", t),
                          info.get("publication_sequence_number", 0))

            return callback

        def sim_callback(data: bytes, info: Mapping[str, Any] | None) -> None:
            recv = int(info.get("received_timestamp", 0)) if info is not None else 0
            t = -1
            if is_clock:
                sim = clock_payload_ns(data)
                if recv and sim is not None:
                    sim_clock.on_clock(recv, sim)
                    t = sim
            else:
                if before is not None:
                    before()
                if recv:
                    t = sim_clock.at(recv)
            if t < 0:
                t = now_ns()
            if info is None:
                write(channel_id, data, t, t, 0)
            else:
                write(channel_id, data, t, int(info.get("source_timestamp", t)),
                      int(info.get("publication_sequence_number", 0)))

        return sim_callback

    # -- finishing ------------------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for what was written so far."""
        start = max(self._start, 0)
        duration = (self._end - self._start) if self._start >= 0 else 0
        topics = []
        for info in self._topics.values():
            topics.append({
                "topic_metadata": {
                    "name": info.name,
                    "type": info.type,
                    "serialization_format": info.serialization_format,
                    "offered_qos_profiles": [dict(q) for q in info.offered_qos_profiles],
                    "type_description_hash": info.type_description_hash,
                },
                "message_count": self._counts[info.channel_id],
            })
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{
                "path": self.file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": self.message_count,
            }],
            "custom_data": dict(self._custom_data) or None,
            "ros_distro": ROS_DISTRO,
        }

    def drops(self) -> dict[str, Any]:
        """The drop accounting written to ``metadata.yaml`` as top-level key ``lcsim_recording``.

        ``dropped_messages`` maps each topic to the number of messages missing between the
        publication sequence numbers received (rmw's ``publication_sequence_number``, counted
        from the first message received), or None where the numbers went backwards (several
        publishers on the topic: not countable); ``dropped_total`` sums the countable ones.
        ``missed_at_start`` maps each topic to the first sequence number received - 1: what its
        publisher sent before we were subscribed (0 in lock-step runs: the plant waits for the
        recorder; a real-time plant starts at once; meaningless for several publishers).
        """
        topics = self._topics.values()
        per = {info.name: self._dropped[info.channel_id] for info in topics}
        return {
            "version": 1,
            "dropped_total": sum(v for v in per.values() if v is not None),
            "dropped_messages": per,
            "missed_at_start": {info.name: self._missed_start[info.channel_id] for info in topics},
        }

    def close(self) -> dict[str, Any]:
        """Finish the file (last chunk, ``rosbag2`` metadata record, summary, footer) and write
        ``metadata.yaml``. Closing twice is harmless.

        Returns
        -------
        dict
            The ``rosbag2_bagfile_information`` mapping written.
        """
        with self._lock:
            meta = self.metadata()
            if self._closed:
                return meta
            self._closed = True
        text = dump_metadata_yaml(meta, self.drops())
        try:
            # rosbag2 embeds the BagMetadata mapping itself (no top-level key) in the file.
            inner = yaml.safe_dump(meta, sort_keys=False, default_flow_style=False)
            self._writer.add_metadata("rosbag2", {"serialized_metadata": inner})
            self._writer.finish()
        finally:
            self._stream.close()
        tmp = self.metadata_path.with_suffix(".yaml.tmp")
        tmp.write_text(text)
        os.replace(tmp, self.metadata_path)  # readers never see a half-written metadata.yaml
        return meta

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError("BagRecorder is closed")

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def clock_payload_ns(data: bytes) -> int | None:
    """The time in a little-endian CDR ``rosgraph_msgs/msg/Clock`` payload (None otherwise)."""
    if len(data) < 12 or data[1] != 0x01:
        return None
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nsec


class ReceptionSimClock:
    """Sim time at any DDS reception instant, from the ``/clock`` messages received so far.

    :meth:`on_clock` records (reception wall time, sim time) of each ``/clock`` message;
    :meth:`at` returns the sim time of the latest clock received at or before an instant (0
    before the first, as a node's clock is before ``/clock``). Bounded: the last ``capacity``
    receptions are kept (older lookups get the oldest kept value); append O(1) amortised,
    lookup O(log capacity).

    Examples
    --------
    >>> c = ReceptionSimClock()
    >>> c.on_clock(100, 5_000)
    >>> c.on_clock(200, 10_000)
    >>> c.at(50), c.at(150), c.at(200), c.at(999)
    (0, 5000, 10000, 10000)
    """

    def __init__(self, capacity: int = 4096) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got capacity={capacity}")
        self._cap = int(capacity)
        self._recv: list[int] = []
        self._sim: list[int] = []
        self._trimmed = False

    def on_clock(self, received_ns: int, sim_ns: int) -> None:
        """Record one ``/clock`` reception."""
        if self._recv and received_ns < self._recv[-1]:
            received_ns = self._recv[-1]  # keep the table sorted (one subscription: in order)
        self._recv.append(int(received_ns))
        self._sim.append(int(sim_ns))
        if len(self._recv) > 2 * self._cap:
            del self._recv[: self._cap], self._sim[: self._cap]
            self._trimmed = True

    def at(self, received_ns: int) -> int:
        """Sim time at reception instant ``received_ns``."""
        i = bisect.bisect_right(self._recv, received_ns)
        if i:
            return self._sim[i - 1]
        return self._sim[0] if self._trimmed and self._sim else 0


def _dump_qos(profiles: Iterable[Mapping[str, Any]]) -> str:
    items = [dict(p) for p in profiles]
    if not items:
        return ""
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


def dump_metadata_yaml(info: Mapping[str, Any], drops: Mapping[str, Any] | None = None) -> str:
    """``metadata.yaml`` text for a ``rosbag2_bagfile_information`` mapping (key order kept).

    ``drops`` (:meth:`BagRecorder.drops`) goes beside it as top-level key ``lcsim_recording``
    (rosbag2 reads only its own key).
    """
    doc: dict[str, Any] = {"rosbag2_bagfile_information": dict(info)}
    if drops is not None:
        doc[DROPS_KEY] = dict(drops)
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)
