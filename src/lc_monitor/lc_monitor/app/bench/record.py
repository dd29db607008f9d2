"""Benchmarks of the recording area: recorder write throughput, ``lcsim analyze`` time.

``recorder_throughput`` measures the recorder's write path exactly as the node runs it: the
subscription callback from :meth:`BagRecorder.make_callback` (raw CDR bytes plus rclpy's
message-info dict, log time from an rclpy ROS-time clock), writing into a chunked, zstd-compressed
bag on disk, then ``close()`` (summary, index, metadata.yaml) — against a plain
``mcap.writer.Writer`` loop writing the same serialized JointState messages with the same chunk
size and compression to a file in the same run. DDS transport is not included: rclpy's executor
delivers far fewer messages per second than either writer can write (ROS-NOTES: ~2,400 round
trips/s), so it would hide the writer. "Zero drops" is checked by reading the bag back: every
message handed to the callback is in the file.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

N_MESSAGES = 100_000
TARGET_RATIO = 0.7
TARGET_RATE = 20_000.0


def _joint_state_payloads(n_distinct: int = 1000) -> list[bytes]:
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    out = []
    for k in range(n_distinct):
        m = JointState()
        m.header.stamp = Time(sec=k // 200, nanosec=(k % 200) * 5_000_000)
        m.name = ["joint1"]
        m.position = [0.001 * k]
        m.velocity = [0.5]
        m.effort = [0.1]
        out.append(serialize_message(m))
    return out


def recorder_throughput(n: int = N_MESSAGES, repeats: int = 3) -> dict[str, Any]:
    """Recorder write path vs a plain mcap writer loop, same messages, same run.

    The two are run alternately ``repeats`` times (``n`` messages each, each into a new file)
    and the best rate of each is kept, so load from other processes on the machine hits both
    alike.
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
    from rclpy.clock import Clock, ClockType

    from lc_monitor.recording.writer import (
        DEFAULT_CHUNK_SIZE,
        BagRecorder,
        ReceptionSimClock,
        message_definition,
    )

    payloads = _joint_state_payloads()
    m = len(payloads)
    clock = Clock(clock_type=ClockType.ROS_TIME)
    definition = message_definition("sensor_msgs/msg/JointState").encode()
    plain_best = rec_best = 0.0
    dropped = 0
    with tempfile.TemporaryDirectory(prefix="lcsim-bench-") as tmp:
        for r in range(repeats):
            # Plain loop: the reference a hand-written recorder would be.
            plain_path = Path(tmp) / f"plain{r}.mcap"
            t0 = time.perf_counter()
            with open(plain_path, "wb") as f:
                w = Writer(f, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
                w.start(profile="ros2", library="bench")
                sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", definition)
                cid = w.register_channel("/joint_states", "cdr", sid)
                for k in range(n):
                    t = clock.now().nanoseconds
                    w.add_message(cid, t, payloads[k % m], t, k)
                w.finish()
            plain_best = max(plain_best, n / (time.perf_counter() - t0))

            # The recorder, through the very callback the node subscribes with.
            t0 = time.perf_counter()
            rec = BagRecorder(Path(tmp) / f"rec{r}")
            rcid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            callback: Callable[[bytes, Any], None] = rec.make_callback(
                rcid, lambda: clock.now().nanoseconds)
            for k in range(n):
                callback(payloads[k % m],
                         {"source_timestamp": k, "publication_sequence_number": k})
            rec.close()
            rec_best = max(rec_best, n / (time.perf_counter() - t0))
            with open(rec.mcap_path, "rb") as f:
                summary = make_reader(f).get_summary()
            # the recorder finishes the file with a summary section holding the statistics
            assert summary is not None and summary.statistics is not None
            dropped += n - summary.statistics.message_count
        # Under use_sim_time (lcsim run): the log time is looked up in the /clock receptions.
        sim = ReceptionSimClock()
        for k in range(4096):
            sim.on_clock(k * 1000, k * 5_000_000)
        t0 = time.perf_counter()
        rec = BagRecorder(Path(tmp) / "recsim")
        rcid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        callback = rec.make_callback(rcid, lambda: clock.now().nanoseconds, sim_clock=sim)
        for k in range(n):
            callback(payloads[k % m], {"source_timestamp": k, "received_timestamp": k,
                                       "publication_sequence_number": k})
        rec.close()
        sim_rate = n / (time.perf_counter() - t0)
    ratio = rec_best / plain_best
    return {
        "name": "recorder_throughput",
        "target": f"recorder >= {TARGET_RATIO} x plain mcap loop and >= {TARGET_RATE:.0f} "
                  "JointState msgs/s, zero drops",
        "messages": n,
        "repeats": repeats,
        "recorder_msgs_per_s": rec_best,
        "recorder_sim_time_msgs_per_s": sim_rate,
        "plain_mcap_msgs_per_s": plain_best,
        "ratio": ratio,
        "ratio_vs_target": ratio / TARGET_RATIO,
        "rate_vs_target": rec_best / TARGET_RATE,
        "dropped": dropped,
        "met": bool(ratio >= TARGET_RATIO and rec_best >= TARGET_RATE and dropped == 0),
    }


def analyze_200s() -> dict[str, Any]:
    """``lcsim analyze`` on a 200 s bag (paper scenario, 200 Hz JointState, scenario stored):
    measurement only (bag read + CDR decode + detector), and with the prediction."""
    from lc_monitor.monitor.offline import analyze_bag
    from lc_monitor.recording.synthetic import synthetic_bag

    with tempfile.TemporaryDirectory(prefix="lcsim-bench-") as tmp:
        folder = synthetic_bag(Path(tmp) / "run200", duration=200.0)
        t0 = time.perf_counter()
        result = analyze_bag(folder, predict=False)
        measure_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        analyze_bag(folder)
        full_s = time.perf_counter() - t0
    return {
        "name": "analyze_200s",
        "target": "lcsim analyze of a 200 s run (reported; the issue sets no goal)",
        "samples": result.samples,
        "seconds_measure_only": measure_s,
        "samples_per_s_measure_only": result.samples / measure_s,
        "seconds_with_prediction": full_s,
        "prediction_share": (full_s - measure_s) / full_s if full_s > 0 else float("nan"),
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [recorder_throughput, analyze_200s]
