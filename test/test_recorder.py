"""The recorder core (lc_monitor.recording.writer): round trip, metadata.yaml, SIGKILL recovery."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from lc_monitor.recording.reader import BagError, open_bag
from lc_monitor.recording.writer import (
    DEFAULT_QOS,
    BagRecorder,
    message_definition,
    qos_profile,
    type_description_hash,
)

JOINTS = ["shoulder", "elbow", "wrist"]


def joint_state(k: int, rng: np.random.Generator) -> JointState:
    m = JointState()
    m.header.stamp = Time(sec=k // 200, nanosec=(k % 200) * 5_000_000)
    m.header.frame_id = "base"
    m.name = list(JOINTS)
    m.position = [float(v) for v in rng.normal(size=3)]
    m.velocity = [float(v) for v in rng.normal(size=3)]
    m.effort = [float(v) for v in rng.normal(size=3)]
    return m


def record_mixed(folder: Path, n: int = 600, **kw):
    """A bag with four topics of four types; returns the messages written per topic."""
    rng = np.random.default_rng(7)
    written: dict[str, list[tuple[int, object]]] = {
        "/joint_states": [], "/clock": [], "/effort": [], "/note": []}
    with BagRecorder(folder, scenario_yaml="pid:\n  ros__parameters:\n    p: 3.0\n", **kw) as rec:
        qos = [qos_profile(history="unknown", depth=0, durability="transient_local")]
        ids = {
            "/joint_states": rec.add_topic("/joint_states", "sensor_msgs/msg/JointState",
                                           [DEFAULT_QOS]),
            "/clock": rec.add_topic("/clock", "rosgraph_msgs/msg/Clock", [DEFAULT_QOS]),
            "/effort": rec.add_topic("/effort", "std_msgs/msg/Float64", qos),
            "/note": rec.add_topic("/note", "std_msgs/msg/String"),
        }
        for k in range(n):
            t = 1_000_000_000 + k * 5_000_000
            msgs: list[tuple[str, object]] = [("/joint_states", joint_state(k, rng))]
            msgs.append(("/clock", Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9))))
            if k % 3 == 0:
                msgs.append(("/effort", Float64(data=float(rng.normal()))))
            if k % 50 == 0:
                msgs.append(("/note", String(data=f"step {k} ✓")))
            for topic, msg in msgs:
                rec.write(ids[topic], serialize_message(msg), t, t - 1000, k)
                written[topic].append((t, msg))
    return written


TYPES = {"/joint_states": JointState, "/clock": Clock, "/effort": Float64, "/note": String}


def test_round_trip_mcap_reader_and_rclpy(tmp_path: Path) -> None:
    written = record_mixed(tmp_path / "run", chunk_size=16 * 1024)
    path = tmp_path / "run" / "run_0.mcap"
    read: dict[str, list] = {k: [] for k in written}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.chunk_count > 1
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        for schema, channel, msg, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            read[channel.topic].append((msg, decoded))
    for topic, items in written.items():
        assert len(read[topic]) == len(items), topic
        for (t, original), (msg, decoded) in zip(items, read[topic], strict=True):
            assert msg.log_time == t and msg.publish_time == t - 1000
            # Second decoder: rclpy's own deserialisation gives the identical message.
            assert deserialize_message(msg.data, TYPES[topic]) == original
            if topic == "/joint_states":
                assert list(decoded.name) == JOINTS
                assert list(decoded.position) == list(original.position)
                assert decoded.header.stamp.nanosec == original.header.stamp.nanosec
            elif topic == "/note":
                assert decoded.data == original.data
    # Our own reader agrees, in log-time order across topics.
    bag = open_bag(tmp_path / "run")
    times = [m.log_time_ns for m in bag.messages()]
    assert times == sorted(times) and len(times) == sum(len(v) for v in written.values())


def test_metadata_yaml_consistent_with_file(tmp_path: Path) -> None:
    written = record_mixed(tmp_path / "b1")
    folder = tmp_path / "b1"
    text = (folder / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["b1_0.mcap"] and info["ros_distro"] == "jazzy"
    with open(folder / "b1_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        stats = summary.statistics
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert info["message_count"] == stats.message_count == sum(map(len, written.values()))
    assert info["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time
    assert info["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    assert info["files"][0]["path"] == "b1_0.mcap"
    assert info["files"][0]["message_count"] == stats.message_count
    by_topic = {c.topic: c for c in summary.channels.values()}
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        ch = by_topic[tm["name"]]
        assert entry["message_count"] == stats.channel_message_counts[ch.id] == len(
            written[tm["name"]])
        assert summary.schemas[ch.schema_id].name == tm["type"]
        assert tm["serialization_format"] == ch.message_encoding == "cdr"
        # The hash is the one in the installed type description, also on the channel.
        share = Path(sys.prefix) / "share" / tm["type"].split("/")[0] / "msg"
        desc = json.loads((share / (tm["type"].split("/")[-1] + ".json")).read_text())
        assert tm["type_description_hash"] == desc["type_hashes"][0]["hash_string"]
        assert tm["type_description_hash"].startswith("RIHS01_")
        assert ch.metadata["topic_type_hash"] == tm["type_description_hash"]
        channel_qos = yaml.safe_load(ch.metadata["offered_qos_profiles"] or "[]")
        assert channel_qos == tm["offered_qos_profiles"]
    effort = next(e for e in info["topics_with_message_count"]
                  if e["topic_metadata"]["name"] == "/effort")
    assert effort["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    # rosbag2 also embeds metadata.yaml in the MCAP file; the scenario is stored beside it.
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"]) == info
    assert records["lcsim_scenario"]["scenario_yaml"].startswith("pid:")


def test_message_definition_has_each_dependency_once() -> None:
    text = message_definition("sensor_msgs/msg/JointState")
    blocks = text.split("=" * 80 + "\n")
    assert blocks[0] == (Path(sys.prefix) / "share/sensor_msgs/msg/JointState.msg").read_text() \
        + "\n"
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert message_definition("no_such_pkg/msg/Nope") == ""
    assert type_description_hash("no_such_pkg/msg/Nope") == ""


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [({"chunk_size": 0}, "chunk_size"), ({"compression": "bz2"}, "compression"),
     ({"max_chunk_age": 0.0}, "max_chunk_age")],
)
def test_bad_parameters_name_themselves(tmp_path: Path, kwargs: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        BagRecorder(tmp_path / "x", **kwargs)


def test_refuses_non_empty_folder_and_bad_topics(tmp_path: Path) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(ValueError, match="exists"):
        BagRecorder(tmp_path / "full")
    with BagRecorder(tmp_path / "ok") as rec:
        with pytest.raises(ValueError, match="absolute"):
            rec.add_topic("joint_states", "sensor_msgs/msg/JointState")
        cid = rec.add_topic("/a", "std_msgs/msg/Float64")
        assert rec.add_topic("/a", "std_msgs/msg/Float64") == cid
        with pytest.raises(ValueError, match="already recorded"):
            rec.add_topic("/a", "std_msgs/msg/String")
        with pytest.raises(ValueError, match="channel_id"):
            rec.write(cid + 5, b"\x00\x01\x00\x00", 0)
    rec.close()  # twice is harmless
    assert open_bag(tmp_path / "ok").message_count == 0


CHILD = textwrap.dedent(
    """
    import sys, time
    from lc_monitor.recording.writer import BagRecorder
    folder, n, mode = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    rec = BagRecorder(folder, chunk_size=4096, max_chunk_age=float("inf"))
    cid = rec.add_topic("/x", "std_msgs/msg/Float64")
    import struct
    def payload(k):
        return b"\\x00\\x01\\x00\\x00" + struct.pack("<d", float(k))
    for k in range(n):
        rec.write(cid, payload(k), 1000 * k)
    print("ready", flush=True)
    k = n
    while mode == "busy":
        rec.write(cid, payload(k), 1000 * k)
        k += 1
    time.sleep(60)
    """
)


def _decode_float(data: bytes) -> float:
    return float(np.frombuffer(data[4:12], dtype="<f8")[0])


@pytest.mark.parametrize("mode", ["idle", "busy"])
def test_sigkill_keeps_every_finished_chunk(tmp_path: Path, mode: str) -> None:
    n = 3000
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path / "killed"), str(n), mode],
                            stdout=subprocess.PIPE, start_new_session=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == b"ready"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    folder = tmp_path / "killed"
    assert not (folder / "metadata.yaml").exists()
    with pytest.raises(BagError, match="truncated"):
        open_bag(folder)
    bag = open_bag(folder, recover=True)
    assert bag.truncated
    values = [_decode_float(m.data) for m in bag.messages()]
    # A prefix of what was written, in order, nothing invented.
    assert values == [float(k) for k in range(len(values))]
    assert bag.message_count == len(values)
    # The same messages written by a writer that finishes cleanly: every chunk but its last
    # one (the chunk still open at the kill) must have survived.
    ref = BagRecorder(tmp_path / "ref", chunk_size=4096, max_chunk_age=float("inf"))
    cid = ref.add_topic("/x", "std_msgs/msg/Float64")
    for k in range(n):
        ref.write(cid, b"\x00\x01\x00\x00" + np.float64(k).tobytes(), 1000 * k)
    ref.close()
    with open(tmp_path / "ref" / "ref_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
        chunks = summary.chunk_indexes
    last = chunks[-1]
    in_last = sum(1 for _ in range(n) if 1000 * _ >= last.message_start_time)
    assert len(chunks) > 5
    if mode == "idle":
        assert len(values) == n - in_last
    else:
        assert len(values) >= n - in_last


def test_reception_sim_clock_equals_brute_force() -> None:
    from lc_monitor.recording.writer import ReceptionSimClock

    rng = np.random.default_rng(11)
    recv = np.cumsum(rng.integers(0, 1000, size=3000))
    sim = np.cumsum(rng.integers(1, 5_000_000, size=3000))
    clock = ReceptionSimClock(capacity=5000)
    for r, s_ in zip(recv, sim, strict=True):
        clock.on_clock(int(r), int(s_))
    for q in rng.integers(-10, int(recv[-1]) + 10, size=500):
        earlier = np.nonzero(recv <= q)[0]
        want = int(sim[earlier[-1]]) if earlier.size else 0
        assert clock.at(int(q)) == want
    small = ReceptionSimClock(capacity=10)  # bounded: only the recent receptions are kept
    for k in range(100):
        small.on_clock(k, 1000 * k)
    assert len(small._recv) <= 20 and small.at(99) == 99_000 and small.at(0) == small._sim[0]


def test_sim_time_log_is_the_clock_at_reception_not_at_processing(tmp_path: Path) -> None:
    from lc_monitor.recording.writer import ReceptionSimClock

    sim_clock = ReceptionSimClock()
    with BagRecorder(tmp_path / "s") as rec:
        ck = rec.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        js = rec.add_topic("/x", "std_msgs/msg/Float64")
        cb_clock = rec.make_callback(ck, lambda: -1, sim_clock=sim_clock, is_clock=True)
        cb_x = rec.make_callback(js, lambda: -1, sim_clock=sim_clock)
        # The clock callbacks run first, all of them, then the messages: a node clock would now
        # say 3 s for every message; the receptions say which clock each one followed.
        for k in range(4):
            c = Clock(clock=Time(sec=k))
            cb_clock(serialize_message(c), {"received_timestamp": 100 * k + 1})
        for k in range(4):
            cb_x(serialize_message(Float64(data=float(k))), {"received_timestamp": 100 * k + 2})
    logs = [m.log_time_ns for m in open_bag(tmp_path / "s").messages(["/x"])]
    assert logs == [0, 1_000_000_000, 2_000_000_000, 3_000_000_000]


def test_drop_accounting_counts_sequence_gaps(tmp_path: Path) -> None:
    """metadata.yaml ``lcsim_recording``: per topic the messages missing between the
    publication sequence numbers written (truth: the numbers we skipped on purpose)."""
    sent = list(range(1, 201))
    lost = {17, 18, 19, 100, 150}  # 5 messages that never arrived
    mixed = [1, 2, 3, 1, 2]  # two publishers interleaving: not countable
    with BagRecorder(tmp_path / "d") as rec:
        a = rec.add_topic("/a", "std_msgs/msg/Float64")
        b = rec.add_topic("/b", "std_msgs/msg/Float64")
        c = rec.add_topic("/c", "std_msgs/msg/Float64")
        payload = serialize_message(Float64(data=1.0))
        for k, seq in enumerate(s for s in sent if s not in lost):
            rec.write(a, payload, k, k, seq)
        for k, seq in enumerate(mixed):
            rec.write(b, payload, k, k, seq)
        rec.write(c, payload, 0, 0, 0)  # no sequence number known: nothing counted
        late = rec.add_topic("/late", "std_msgs/msg/Float64")
        for k, seq in enumerate(range(5, 9)):  # subscribed after the publisher's first 4
            rec.write(late, payload, k, k, seq)
    doc = yaml.safe_load((tmp_path / "d" / "metadata.yaml").read_text())
    drops = doc["lcsim_recording"]
    assert drops["dropped_messages"] == {"/a": len(lost), "/b": None, "/c": 0, "/late": 0}
    assert drops["missed_at_start"] == {"/a": 0, "/b": 0, "/c": 0, "/late": 4}
    assert drops["dropped_total"] == len(lost)
    assert open_bag(tmp_path / "d").recording == drops


def test_file_carries_data_and_summary_crcs(tmp_path: Path) -> None:
    """The data-section CRC (DataEnd) and the summary CRC (Footer) are written and equal
    zlib.crc32 of the bytes they cover (MCAP spec), computed here from the raw file."""
    record_mixed(tmp_path / "c")
    data = (tmp_path / "c" / "c_0.mcap").read_bytes()
    footer = data[-8 - 29:-8]
    assert footer[0] == 0x02  # Footer opcode
    summary_start, _offsets, summary_crc = struct.unpack_from("<QQI", footer, 9)
    assert summary_crc == zlib.crc32(data[summary_start:len(data) - 8 - 4])
    # DataEnd: opcode 0x0F, length 4, crc; right before the summary.
    de = data[summary_start - 13:summary_start]
    assert de[0] == 0x0F and struct.unpack_from("<Q", de, 1)[0] == 4
    assert struct.unpack_from("<I", de, 9)[0] == zlib.crc32(data[:summary_start - 13])
