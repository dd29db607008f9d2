"""DDS: the recorder node records a live publisher (``lcsim replay`` of a bag) in sim time.

Own ROS_DOMAIN_ID (a lease in the launcher's lock directory), every process in its own session,
stopped by SIGINT/SIGTERM to its group and reaped.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from lc_monitor.app.launcher import DomainLease
from lc_monitor.recording.reader import open_bag
from lc_monitor.recording.writer import BagRecorder, qos_profile

pytestmark = pytest.mark.dds

PERIOD_NS = 5_000_000
SHM = Path("/dev/shm")
SCENARIO = "# lcsim scenario 'dds-test'\nplant:\n  ros__parameters:\n    mass: 1.0\n"


@contextlib.contextmanager
def domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other run on this host holds (the launcher's lock files)."""
    with DomainLease(seed=os.getpid()) as lease:
        yield lease.domain_id


class Procs:
    """Started processes; stop() signals each group, escalates, and reaps."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env, self.log_dir, self.items = env, log_dir, []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "wb")
        p = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        self.items.append((p, log))
        return p

    def stop(self, p: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        for s, wait in ((sig, timeout), (signal.SIGKILL, 5.0)):
            if p.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, s)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=wait)
        return p.wait()

    def stop_all(self) -> None:
        for p, log in self.items:
            self.stop(p, timeout=5.0)
            log.close()


def recorder_exe() -> list[str]:
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("lc_monitor")) / "lib" / "lc_monitor" / "recorder"
    return [str(exe)]


def lcsim_exe() -> list[str]:
    exe = shutil.which("lcsim")
    return [exe] if exe else [sys.executable, "-m", "lc_monitor.app.cli"]


def source_bag(folder: Path, n: int = 400) -> Path:
    with BagRecorder(folder) as rec:
        js = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile()])
        note = rec.add_topic("/note", "std_msgs/msg/String", [qos_profile()])
        for k in range(n):
            ns = 1_000_000_000 + k * PERIOD_NS
            m = JointState(name=["joint1", "joint2"], position=[0.01 * k, -1.0],
                           velocity=[1.0, 0.0], effort=[0.5, 0.0])
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            rec.write(js, serialize_message(m), ns)
            if k % 40 == 0:
                rec.write(note, serialize_message(String(data=f"k={k}")), ns)
    return folder


def fastdds_shm_files(pid: int) -> set[str]:
    """The Fast DDS files in /dev/shm (``fastrtps_*``) process ``pid`` has open or mapped."""
    fds = {os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()}
    maps = {line.split(maxsplit=5)[-1].strip()
            for line in Path(f"/proc/{pid}/maps").read_text().splitlines()
            if len(line.split(maxsplit=5)) == 6}
    return {Path(f).name for f in fds | maps if f.startswith(str(SHM / "fastrtps_"))}


def wait_for(path: Path, text: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.05)
    raise AssertionError(f"{text!r} not in {path} after {timeout} s: "
                         f"{path.read_text(errors='replace') if path.exists() else ''}")


def start_recorder(procs: Procs, tmp: Path, name: str, **params) -> subprocess.Popen:
    pfile = tmp / f"{name}.yaml"
    pfile.write_text(yaml.safe_dump({"recorder": {"ros__parameters": params}}))
    p = procs.start(name, [*recorder_exe(), "--ros-args", "--params-file", str(pfile)])
    wait_for(tmp / f"{name}.log", "recording into", 20.0)
    return p


def test_recorder_records_a_live_publisher_in_sim_time(tmp_path: Path) -> None:
    src = source_bag(tmp_path / "src")
    original = open_bag(src)
    with domain_id() as dom:
        env = {**os.environ, "ROS_DOMAIN_ID": str(dom), "PYTHONUNBUFFERED": "1"}
        env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        procs = Procs(env, tmp_path)
        try:
            rec = start_recorder(procs, tmp_path, "recorder", output=str(tmp_path / "live"),
                                 use_sim_time=True, topics=[], scenario_yaml=SCENARIO)
            replay = subprocess.run(
                [*lcsim_exe(), "replay", str(src), "--rate", "2", "--wait-for-subscribers",
                 "30", "--delay", "0.5"], env=env, capture_output=True, text=True, timeout=60)
            assert replay.returncode == 0, replay.stderr
            time.sleep(0.5)
            assert procs.stop(rec, signal.SIGINT) == 0
            # SIGTERM finishes a bag just as cleanly.
            rec2 = start_recorder(procs, tmp_path, "recorder2", output=str(tmp_path / "term"),
                                  topics=["/note"])
            assert procs.stop(rec2, signal.SIGTERM) == 0
        finally:
            procs.stop_all()
    live = open_bag(tmp_path / "live")
    assert not live.truncated and live.metadata is not None
    assert live.scenario_yaml == SCENARIO
    for topic, cls in (("/joint_states", JointState), ("/note", String)):
        sent = [m.data for m in original.messages([topic])]
        got = [m.data for m in live.messages([topic])]
        # Every message, in order, with the content sent.
        assert [deserialize_message(d, cls) for d in got] == [
            deserialize_message(d, cls) for d in sent], topic
        # Raw subscription, no re-encoding: the bytes are the wire bytes, i.e. what was sent
        # up to the trailing alignment padding DDS adds (to a multiple of 4).
        for g, o in zip(got, sent, strict=True):
            assert g[: len(o)] == o and set(g[len(o):]) <= {0}
            assert len(g) % 4 == 0 and len(g) - len(o) < 4
    # Log time is sim time at the message's DDS reception: the replay publishes each message's
    # /clock just before it, so the recorder logs the message at exactly its original time,
    # whatever order its executor ran the two callbacks in (a clock and its message may, rarely,
    # arrive the other way round).
    sent_t = [m.log_time_ns for m in original.messages(["/joint_states"])]
    got_t = [m.log_time_ns for m in live.messages(["/joint_states"])]
    # A message DDS delivers late (a reliable resend on a loaded machine) is logged later, at
    # its real reception (negative lag); none is logged before the clock published before it.
    lag = [s - g for s, g in zip(sent_t, got_t, strict=True)]
    assert all(d <= 2 * PERIOD_NS for d in lag), sorted(set(lag))
    assert sum(d == 0 for d in lag) >= 0.95 * len(lag)
    assert got_t == sorted(got_t)
    assert live.topics["/clock"].message_count >= len(sent_t)
    info = live.metadata
    counts = {e["topic_metadata"]["name"]: e["message_count"]
              for e in info["topics_with_message_count"]}
    assert counts["/joint_states"] == len(sent_t) and info["message_count"] == sum(counts.values())
    js_meta = next(e["topic_metadata"] for e in info["topics_with_message_count"]
                   if e["topic_metadata"]["name"] == "/joint_states")
    assert js_meta["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert js_meta["type_description_hash"].startswith("RIHS01_")
    term = open_bag(tmp_path / "term")
    assert not term.truncated and term.metadata is not None


def test_lcsim_run_record_then_analyze_equals_online(tmp_path: Path) -> None:
    """A real run (plant, PID, monitor, recorder over DDS): the offline analysis of its bag
    gives exactly the statuses the monitor published."""
    from lc_monitor.monitor.offline import analyze_bag

    bag = tmp_path / "bags" / "run1"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(
        [*lcsim_exe(), "run", "--scenario", "coulomb-pid", "--duration", "4", "--record",
         str(bag), "--no-reference", "--log-dir", str(tmp_path / "logs")],
        env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    res = analyze_bag(bag)
    assert res.scenario_source == "bag" and res.scenario_name == "coulomb-pid"
    assert res.samples == 801  # 4 s at 5 ms, k = 0..800
    assert res.online_statuses > 0 and res.compared == res.online_statuses
    assert res.equal is True, res.mismatches[:5]
    assert res.friction is not None and len(res.friction) == res.samples


def test_recorder_node_killed_keeps_its_finished_chunks(tmp_path: Path) -> None:
    src = source_bag(tmp_path / "src", n=600)  # 3 s at 200 Hz
    sent = [deserialize_message(m.data, JointState)
            for m in open_bag(src).messages(["/joint_states"])]
    with domain_id() as dom:
        # A SIGKILLed Fast DDS participant leaves its shared-memory segment and ports in
        # /dev/shm, and its peers' ports it had open (their reference counts never drop): UDP
        # only, so the kill leaves nothing there for anyone to clean up.
        env = {**os.environ, "ROS_DOMAIN_ID": str(dom), "PYTHONUNBUFFERED": "1",
               "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
        procs = Procs(env, tmp_path)
        try:
            rec = start_recorder(procs, tmp_path, "recorder", output=str(tmp_path / "killed"),
                                 use_sim_time=True, topics=["/joint_states"],
                                 max_chunk_age=0.3)
            replay = procs.start("replay", [*lcsim_exe(), "replay", str(src), "--topics",
                                            "/joint_states", "--wait-for-subscribers", "30",
                                            "--delay", "0.5"])
            # Kill the recorder while the replay is half-way through.
            wait_for(tmp_path / "killed" / "killed_0.mcap", "", 5.0)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and (
                    (tmp_path / "killed" / "killed_0.mcap").stat().st_size < 4000):
                time.sleep(0.05)
            assert fastdds_shm_files(rec.pid) == set(), "UDP only: no shared memory to leave"
            assert procs.stop(rec, signal.SIGKILL) == -signal.SIGKILL
            procs.stop(replay, timeout=30)
        finally:
            procs.stop_all()
    folder = tmp_path / "killed"
    assert not (folder / "metadata.yaml").exists()
    with pytest.raises(ValueError, match="truncated"):
        open_bag(folder)
    bag = open_bag(folder, recover=True)
    got = [deserialize_message(m.data, JointState) for m in bag.messages(["/joint_states"])]
    # Something was saved, and it is exactly the start of what was sent.
    assert 0 < len(got) < len(sent)
    assert got == sent[: len(got)]


def _children(pid: int) -> dict[int, str]:
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
    return out


def test_a_stopped_recorder_pauses_the_lockstep_loop_and_loses_nothing(tmp_path: Path) -> None:
    """Back-pressure: the recorder is frozen (SIGSTOP) for 3 s mid-run; the lock-step plant
    waits for it instead of losing samples. Truth: k = 0..n-1 of the run, publication sequence
    numbers 1..n of each lock-step topic, and the plant's own log saying it waited."""
    bag = tmp_path / "bags" / "bp"
    logs = tmp_path / "logs"
    n = 6001  # 30 s at 5 ms
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    run = subprocess.Popen(
        [*lcsim_exe(), "run", "--scenario", "coulomb-pid", "--duration", "30", "--record",
         str(bag), "--no-reference", "--log-dir", str(logs)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    try:
        wait_for(logs / "plant.log", "t = 0", 120.0)
        rec = [p for p, cmd in _children(run.pid).items() if "/lc_monitor/recorder " in cmd]
        assert len(rec) == 1
        os.kill(rec[0], signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(rec[0], signal.SIGCONT)
        out, _ = run.communicate(timeout=240)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGINT)
            run.wait(timeout=30)
    assert run.returncode == 0, out
    assert "a reader is behind" in (logs / "plant.log").read_text()
    b = open_bag(bag)
    assert b.recording is not None and b.recording["dropped_total"] == 0
    for topic in ("/joint_states", "/clock", "/friction_force", "/joint_commands"):
        seq = [m.sequence for m in b.messages([topic], file_order=True)]
        assert seq == list(range(1, n + 1)), topic
    stamps = sorted(m.log_time_ns for m in b.messages(["/clock"]))
    assert stamps == [k * PERIOD_NS for k in range(n)]


def test_reference_recorded_then_analyze_equals_online(dds) -> None:
    """A monitor that takes the joints' references from a topic (``reference_source.py``: a
    moving reference for two joints, a constant one for two), recorded with everything it
    published: ``lcsim analyze`` replays the monitor's applied references before the same
    samples, so offline == online for every joint, with the verdicts only the reference gives
    (a dwelling wave that is commanded: OK; a smooth oscillation around a constant
    reference: WARN)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Int64

    from lc_monitor.monitor.offline import analyze_joints

    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here))
    from reference_source import JOINTS

    bag = dds.tmp / "bags" / "refs"
    params = dds.params({
        "recorder": {"output": str(bag), "topics": [""], "use_sim_time": False},
        "monitor": {"joints": list(JOINTS), "predict": False,
                    "reference_topic": "reference_states"}})
    rec = dds.start("recorder", "lc_monitor", "recorder", params)
    assert dds.spin_until(lambda: "recording into" in dds.log_of(rec), 60.0), dds.logs()
    mon = dds.start("monitor", "lc_monitor", "monitor", params)
    src = dds.group.start_python("reference_source", [
        str(here / "reference_source.py"), "--subscribers", "2", "--duration", "12"])
    latest: dict[str, dict[str, str]] = {}
    progress: list[int] = []
    obs = dds.node("observer")

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            latest[st.name] = {kv.key: kv.value for kv in st.values}

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    obs.create_subscription(Int64, "/recorder/progress", lambda m: progress.append(m.data), 10)

    def done() -> int | None:
        text = dds.log_of(src)
        return int(text.split("done ", 1)[1].split()[0]) if "done " in text else None

    assert dds.spin_until(lambda: done() is not None, 120.0), dds.logs()
    sent = done()

    def all_samples() -> bool:
        return all(latest.get(f"/monitor: {j}", {}).get("samples") == str(sent) for j in JOINTS)

    assert dds.spin_until(all_samples, 60.0), f"{sent}: {latest}\n{dds.logs()}"
    last_ns = int(latest[f"/monitor: {JOINTS[0]}"]["last_stamp_ns"])
    # the recorder has written every sample (its progress), then the monitor stops
    assert dds.spin_until(lambda: bool(progress) and progress[-1] >= last_ns, 60.0), progress[-3:]
    assert dds.group.stop_one(mon) == 0
    assert dds.group.stop_one(rec) == 0

    analysis = analyze_joints(bag)
    assert analysis.topic == "/joint_states"  # not the references, nor the monitor's log
    assert set(analysis.joints) == set(JOINTS)
    expected = {"lift": "OK", "elbow": "WARN", "wrist": "OK", "roll": "WARN"}
    for joint, r in analysis.joints.items():
        assert r.samples == sent and r.compared > 0, (joint, r.to_dict())
        assert r.equal is True, (joint, r.mismatches[:5])
        assert r.reference == "/monitor/applied_reference"
        assert r.offline["level"] == expected[joint], (joint, r.offline["hunting"])
        assert latest[f"/monitor: {joint}"]["hunting_verdict"] == r.offline["hunting"]["verdict"]
    # a moving reference is applied sample by sample, a constant one once
    assert analysis.joints["lift"].references >= sent - 1
    assert analysis.joints["elbow"].references == 1
    proc = subprocess.run([*lcsim_exe(), "analyze", str(bag), "--json"], capture_output=True,
                          text=True, timeout=300)
    out = json.loads(proc.stdout)
    assert out["joints_equal"] is True, proc.stdout
    # exit 1 only for what a wall-clock source on this loaded machine can cause: holes in the
    # sample stamps (timer jitter), never a difference
    assert proc.returncode == (0 if out["joints_complete"] else 1), proc.stderr
