"""DDS: ``lcsim run`` end to end, two runs at once.

canudas1995 (LuGre hunting, period ~24 s, sustained from ~68 s) and coulomb-pid (converges) run
concurrently. Each must be on its own domain and see exactly its own samples: had one monitor
received the other's ``joint_states`` (same topic, same joint name, same stamps), its sample count
would exceed the number the plant published and its detector would see time going back.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from lc_monitor.app.commands import run as run_cmd
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import n_samples

pytestmark = pytest.mark.dds

RUNS = {"canudas1995": 75.0, "coulomb-pid": 40.0}


def test_two_concurrent_runs_isolated_and_monitor_verdicts(tmp_path):
    procs = {}
    for name, duration in RUNS.items():
        cmd = [sys.executable, "-m", "lc_monitor.app.cli", "run", "--scenario", name,
               "--duration", str(duration), "--json", "--no-reference",
               "--prediction-wait", "0", "--log-dir", str(tmp_path / name)]
        procs[name] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       env=dict(os.environ), start_new_session=True)
    results = {}
    try:
        for name, p in procs.items():
            out, err = p.communicate(timeout=240)
            assert p.returncode == 0, f"{name}: rc={p.returncode}\n{err.decode()[-2000:]}"
            results[name] = json.loads(out)
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, 2)
                p.wait(timeout=30)
    assert results["canudas1995"]["domain_id"] != results["coulomb-pid"]["domain_id"]
    for name, duration in RUNS.items():
        r = results[name]
        sc = load_scenario(name)
        assert r["samples"] == n_samples(duration, sc.control_period), name
        assert r["online"]["last_stamp_ns"] == round(duration / sc.control_period) * (
            sc.control_period_ns)
        assert r["online"]["samples"] == r["samples"]  # typed like lcsim simulate's JSON
        # every node stopped by SIGINT exits cleanly (0), none needed SIGKILL
        assert all(code == 0 for code in r["exit_codes"].values()), r["exit_codes"]
    can = results["canudas1995"]["online"]
    assert can["detected"] is True, can
    # the hunting cycle of this scenario: ~24 s period, ~6 cm amplitude (in-process reference)
    assert 20.0 < can["measured_period"] < 28.0
    assert 0.03 < can["measured_amplitude"] < 0.1
    assert results["canudas1995"]["online"]["message"].startswith("limit cycle")
    coul = results["coulomb-pid"]["online"]
    assert coul["detected"] is False, coul
    assert coul["measured_amplitude"] is None  # no cycle: null, not the string "nan"
    assert results["coulomb-pid"]["online"]["message"].startswith("no limit cycle")


def _processes_mentioning(text: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().decode(errors="replace")
            with open(f"/proc/{d}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmd and state != "Z":
            out.append(int(d))
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_stopped_by_signal_leaves_no_processes(tmp_path, sig):
    log_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "lc_monitor.app.cli", "run", "--scenario", "paper",
           "--duration", "1000", "--no-reference", "--log-dir", str(log_dir)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        # wait until the nodes run (the params file path is on each node's command line)
        while len(_processes_mentioning(str(log_dir))) < 3 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(_processes_mentioning(str(log_dir))) >= 3
        time.sleep(1.0)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err.decode()[-1000:]
    assert "interrupted" in err.decode()
    assert _processes_mentioning(str(log_dir)) == []


def _node_pid(log_dir: str, exe: str) -> int | None:
    for pid in _processes_mentioning(log_dir):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().decode(errors="replace").split("\0")
        except OSError:
            continue
        if any(a.endswith(f"/lib/{exe}") for a in args):
            return pid
    return None


@pytest.mark.parametrize("exe", ["friction_plant/plant", "lc_monitor/monitor"])
def test_a_node_that_dies_ends_the_run_with_one_line_and_status_3(tmp_path, exe):
    log_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "lc_monitor", "run", "--scenario", "paper",
           "--duration", "1000", "--no-reference", "--log-dir", str(log_dir)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 240   # a cold numba cache on a loaded machine is slow
        # wait until the monitor has the loop's model (the plant's and the pid's parameters
        # read, its log line written): every node is up and serving
        monitor_log = log_dir / "monitor.log"
        while time.monotonic() < deadline and not (
                monitor_log.exists() and "prediction: joint1: " in monitor_log.read_text()):
            time.sleep(0.2)
        assert monitor_log.exists() and "prediction: joint1: " in monitor_log.read_text(), \
            list(log_dir.glob("*.log"))
        pid = _node_pid(str(log_dir), exe)
        assert pid is not None, list(log_dir.glob("*.log"))
        groups = set(_processes_mentioning(str(log_dir)))  # each node leads its own group
        os.kill(pid, signal.SIGKILL)
        _, err = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(timeout=60)
    text = err.decode()
    name = exe.split("/")[1]
    assert p.returncode == 3, text[-1000:]
    # the progress lines aside (one every few seconds when stderr is not a terminal): one line
    lines = [ln for ln in text.strip().splitlines() if not ln.startswith("lcsim run: t = ")]
    assert len(lines) == 1, text
    assert f"node {name} (exit code -9, log {log_dir / (name + '.log')})" in lines[0], text
    assert _processes_mentioning(str(log_dir)) == []
    assert _live_in_groups(groups) == []  # nor anything they spawned (the prediction worker)


def _live_processes() -> Iterator[tuple[int, int, int]]:
    """``(pid, parent pid, process group)`` of every process that is not a zombie."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            yield int(d), int(fields[1]), int(fields[2])


def _live_in_groups(groups: set[int]) -> list[int]:
    return [pid for pid, _, pgid in _live_processes() if pgid in groups]


def _children_of(pid: int) -> list[int]:
    """Live processes whose parent is ``pid``."""
    return [p for p, ppid, _ in _live_processes() if ppid == pid]


def test_a_killed_run_leaves_no_nodes_running_nor_its_domain_free(tmp_path):
    # `lcsim run` SIGKILLed runs none of its cleanup: the kernel sends each node SIGTERM (its
    # death signal), each stops as on SIGINT (the recorder finishes its bag), and the domain
    # stays leased until the last one is gone (they hold the lease's lock).
    from lc_monitor.app.launcher import DomainLease
    from lc_monitor.recording.reader import open_bag

    log_dir, bag = tmp_path / "run", tmp_path / "bag"
    cmd = [sys.executable, "-m", "lc_monitor", "run", "--scenario", "paper", "--duration",
           "1000", "--no-reference", "--record", str(bag), "--log-dir", str(log_dir)]
    with open(tmp_path / "lcsim.err", "wb") as err:  # a file: nobody reads a pipe after the kill
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
    groups: set[int] = set()
    try:
        deadline = time.monotonic() + 240   # a cold numba cache on a loaded machine is slow
        plant_log = log_dir / "plant.log"
        # the plant's t = 0: every node (the recorder too) is up and matched
        while time.monotonic() < deadline and not (
                plant_log.exists() and "subscribers matched: t = 0" in plant_log.read_text()):
            assert p.poll() is None, (tmp_path / "lcsim.err").read_text()[-2000:]
            time.sleep(0.2)
        assert plant_log.exists() and "t = 0" in plant_log.read_text(), \
            (tmp_path / "lcsim.err").read_text()[-2000:]
        groups = set(_children_of(p.pid))  # each node leads its own group
        assert len(groups) == 4, groups  # recorder, monitor, pid, plant
        with open(f"/proc/{min(groups)}/environ", "rb") as f:
            env = dict(kv.split(b"=", 1) for kv in f.read().split(b"\0") if b"=" in kv)
        domain_id = int(env[b"ROS_DOMAIN_ID"])
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        try:  # lcsim is gone: while any node lives the id must still be taken
            DomainLease(domain_id).release()
            taken = False
        except RuntimeError:
            taken = True
        assert taken or _live_in_groups(groups) == [], "the domain was free while nodes ran"
        deadline = time.monotonic() + 60
        while _live_in_groups(groups) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _live_in_groups(groups) == []
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        for g in groups:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(g, signal.SIGKILL)
    DomainLease(domain_id).release()  # free once the last node is gone
    for name in ("recorder", "monitor", "pid", "plant"):
        assert "Traceback" not in (log_dir / f"{name}.log").read_text(), name
    recorded = open_bag(bag)  # metadata.yaml written, its counts the file's
    assert recorded.metadata is not None and not recorded.truncated
    assert recorded.topics["/joint_states"].message_count > 0


def test_arm_run_warns_for_the_hunting_joint_only(tmp_path):
    # One plant, one pid and one monitor for four joints; the joints are independent loops, so
    # each joint's verdict and cycle must be the in-process loop's (lc_monitor.simulate).
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.scenario import load_scenario_file
    from lc_monitor.simulate import simulate

    duration = 40.0
    cmd = [sys.executable, "-m", "lc_monitor.app.cli", "run", "--scenario", "arm",
           "--duration", str(duration), "--json", "--no-reference", "--prediction-wait", "0",
           "--log-dir", str(tmp_path / "arm")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout)
    sf = load_scenario_file("arm")
    assert r["joints"] == list(sf.joints)
    for joint, loop in sf.joints.items():
        ref = simulate(loop, duration)
        truth = measure_limit_cycle(ref.t, ref.x, cycles=2)
        on = r["online_by_joint"][joint]
        assert on["samples"] == len(ref.t), joint
        assert r["online_levels"][joint] == ("WARN" if truth.detected else "OK"), (joint, r)
        if truth.detected:
            assert on["measured_period"] == pytest.approx(truth.period, rel=0.02)
            assert on["measured_amplitude"] == pytest.approx(truth.amplitude, rel=0.02)
    assert list(r["online_levels"].values()).count("WARN") == 1, r["online_levels"]
    # stderr is not a terminal here: progress as plain lines, no carriage-return spinner
    assert "\r" not in p.stderr and "\x1b" not in p.stderr
    if r["wall_time"] > 2 * run_cmd.PROGRESS_EVERY:
        assert re.search(rf"^lcsim run: t = [\d.]+ / {duration:.1f} s simulated", p.stderr,
                         re.M), p.stderr[-2000:]
