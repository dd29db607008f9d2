"""Benchmarks of the ROS 2 side: lock-step loop rate against the DDS ping-pong ceiling, monitor CPU.

``lockstep_vs_pingpong`` measures, in one run on one leased ``ROS_DOMAIN_ID``:

1. the raw round-trip rate of a two-process rclpy ping-pong (std_msgs/Float64, reliable, wait
   for the echo before the next send) -- the physical limit of any lock-step loop over DDS here --
   with the hot-subscription fast path the nodes use (alternating with the loop runs: pp, loop,
   pp, loop, pp; the reference is the mean of the ping-pongs) and with a plain rclpy executor;
2. the lock-step control steps per second of the three-node loop (plant + PID + monitor, the
   ``paper`` scenario), as the plant measures it between t = 0 and ``end_time``;
3. the monitor process's CPU time per sample over that run (``/proc/<pid>/stat``).

Target: loop rate >= 0.8 x the fast-path ping-pong rate. ``monitor_core_per_sample`` is the pure
core cost (no DDS). ``monitor_joints_per_sample`` is what the monitor node does per JointState
of 1, 6 and 20 joints (one decode of the rclpy-serialised bytes, then one detector update per
joint, :class:`~lc_monitor.monitor.joints.JointMonitors`), per joint-sample, against 20 us.
Run as ``python -m lc_monitor.app.bench.ros echo`` it is the echo side.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

TARGET_RATIO = 0.8
PING_COUNT = 4000
LOOP_SIM_SECONDS = 100.0  # 20000 steps: past the 10000-deep writer history (steady state)
LOOP_ROUNDS = 2  # loop runs, each bracketed by ping-pong runs


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _echo(fast: bool) -> None:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from friction_plant.transport import FastPath, spin_fast

    rclpy.init()
    node = Node("bench_echo")
    pub = node.create_publisher(Float64, "pong", 10)
    sub = node.create_subscription(Float64, "ping", pub.publish, 10)
    try:
        if fast:
            spin_fast(node, FastPath(node, sub, pub.publish))
        else:
            rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _ping(domain_id: int, fast: bool, n: int) -> float:
    """Round trips per second against a running echo on ``domain_id``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from friction_plant.transport import FastPath

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node("bench_ping", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    count = [0]
    pub = node.create_publisher(Float64, "ping", 10)
    msg = Float64()

    def on_pong(m: Float64) -> None:
        count[0] += 1
        if count[0] < n:
            pub.publish(msg)

    sub = node.create_subscription(Float64, "pong", on_pong, 10)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("ping-pong echo never matched")
        time.sleep(0.3)  # both ends of both matches complete
        fp = FastPath(node, sub, on_pong)
        t0 = time.perf_counter()
        pub.publish(msg)
        while count[0] < n:
            if fast:
                if not fp.poll(1.0):
                    raise RuntimeError("ping-pong echo stopped answering")
            else:
                ex.spin_once(timeout_sec=1.0)
        return (n - 1) / (time.perf_counter() - t0)
    finally:
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


def _pingpong(domain_id: int, log_dir: Path, fast: bool) -> float:
    from lc_monitor.app.launcher import ProcessGroup

    with ProcessGroup(domain_id, log_dir=log_dir) as group:
        group.start_python("echo", ["-m", "lc_monitor.app.bench.ros", "echo",
                                    "fast" if fast else "executor"])
        return _ping(domain_id, fast, PING_COUNT)


def _lockstep(domain_id: int, log_dir: Path) -> dict[str, float]:
    from lc_monitor.app.launcher import (
        ProcessGroup,
        node_sections,
        params_file,
        plant_profiles_env,
    )
    from lc_monitor.scenario import load_scenario

    sc = load_scenario("paper")
    sections = node_sections(sc.sections, duration=LOOP_SIM_SECONDS, subscribers=2)
    sections["monitor"]["predict"] = False  # the rate of the loop, not of a DF table build
    pfile = params_file(sections, log_dir / "params.yaml")
    ros = ["--params-file", str(pfile)]
    with ProcessGroup(domain_id, log_dir=log_dir) as group:
        mon = group.start_node("monitor", "lc_monitor", "monitor", ros)
        pid = group.start_node("pid", "lc_pid", "pid", ros)
        plant = group.start_node("plant", "friction_plant", "plant", ros,
                                 env=plant_profiles_env(log_dir))  # as `lcsim run` starts it
        procs = {"monitor": mon, "pid": pid, "plant": plant}
        assert plant.log_path is not None
        deadline = time.monotonic() + 120.0
        cpu0 = None
        text = ""
        while time.monotonic() < deadline:
            text = plant.log_path.read_text(errors="replace")
            if cpu0 is None and "t = 0" in text:
                cpu0 = {k: _cpu_seconds(p.pid) for k, p in procs.items()}
            if "end_time" in text:
                break
            time.sleep(0.05)
        m = re.search(r"(\d+) steps in ([\d.]+) s wall \(([\d.]+) steps/s\)", text)
        if m is None or cpu0 is None:
            raise RuntimeError(f"lock-step run did not finish; plant log:\n{text[-2000:]}")
        time.sleep(0.5)  # let the monitor drain its queue before reading its CPU time
        steps = int(m.group(1))
        out = {"loop_steps_per_s": float(m.group(3)), "loop_steps": float(steps),
               "loop_wall_s": float(m.group(2))}
        for k, p in procs.items():
            out[f"{k}_cpu_us_per_sample"] = (_cpu_seconds(p.pid) - cpu0[k]) / (steps + 1) * 1e6
        return out


def lockstep_vs_pingpong() -> dict[str, Any]:
    """Loop rate vs ping-pong rate in the same run, and the monitor's CPU per sample."""
    from lc_monitor.app.launcher import DomainLease

    with DomainLease() as lease, TemporaryDirectory(prefix="lcsim-bench-ros-") as tmp:
        base = Path(tmp)
        # Ping-pong and loop alternate (pp, loop, pp, loop, pp): this machine's DDS rate drifts
        # by ~10 % within a minute, so each is averaged over the same stretch of time.
        pps: list[float] = []
        loops: list[dict[str, float]] = []
        for i in range(LOOP_ROUNDS):
            (base / f"pp{i}").mkdir()
            pps.append(_pingpong(lease.domain_id, base / f"pp{i}", fast=True))
            (base / f"loop{i}").mkdir()
            loops.append(_lockstep(lease.domain_id, base / f"loop{i}"))
        (base / "pp_end").mkdir()
        pps.append(_pingpong(lease.domain_id, base / "pp_end", fast=True))
        (base / "ppx").mkdir()
        pp_exec = _pingpong(lease.domain_id, base / "ppx", fast=False)
    pp_fast = sum(pps) / len(pps)
    loop = {k: sum(lp[k] for lp in loops) / len(loops) for k in loops[0]}
    ratio = loop["loop_steps_per_s"] / pp_fast
    return {
        "name": "ros.lockstep_vs_pingpong",
        "target": f"lock-step loop >= {TARGET_RATIO} x two-process ping-pong (same run)",
        "ratio": ratio,
        "met": ratio >= TARGET_RATIO,
        "pingpong_round_trips_per_s": pp_fast,
        "pingpong_runs": pps,
        "loop_runs_steps_per_s": [lp["loop_steps_per_s"] for lp in loops],
        "pingpong_executor_round_trips_per_s": pp_exec,
        **loop,
        "loop_over_executor_pingpong": loop["loop_steps_per_s"] / pp_exec,
        "ratio_vs_target": ratio / TARGET_RATIO,
    }


def monitor_core_per_sample(n: int = 200_000) -> dict[str, Any]:
    """CPU time of ``MonitorCore.on_sample`` per sample (pure core, seeded noisy cycle)."""
    import numpy as np

    from lc_monitor.monitor.core import MonitorCore

    rng = np.random.default_rng(5)
    ns = (np.arange(n, dtype=np.int64) * 5_000_000).tolist()
    x = (1.0 + 0.05 * np.sin(np.arange(n) * 0.005 * 2 * np.pi / 3.0)
         + 1e-5 * rng.normal(size=n)).tolist()
    core = MonitorCore(auto_predict=False)
    on_sample = core.on_sample
    t0 = time.process_time()
    for k, xk in zip(ns, x, strict=True):
        on_sample(k, xk)
    us = (time.process_time() - t0) / n * 1e6
    target = 10.0
    return {"name": "ros.monitor_core_per_sample", "target": f"<= {target} us per sample",
            "ratio": us / target, "met": us <= target, "core_us_per_sample": us,
            "ratio_vs_target": target / us}


JOINTS_TARGET_US = 20.0
JOINT_COUNTS = (1, 6, 20)
JOINT_SAMPLES = 600_000  # joint-samples per joint count (messages = this / joints)


def monitor_joints_per_sample(samples: int = JOINT_SAMPLES) -> dict[str, Any]:
    """CPU per joint-sample of decode + JointMonitors.on_message, for 1, 6 and 20 joints.

    The messages are what rclpy serialises (a :class:`~friction_plant.cdr.CdrTemplate` of a
    JointState with every array filled), packed in batches outside the timed part; each joint
    moves along a seeded noisy stick-slip-like wave of its own phase.
    """
    import numpy as np
    from sensor_msgs.msg import JointState

    from friction_plant.cdr import CdrTemplate, JointStateDecoder
    from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS
    from lc_monitor.monitor.joints import JointMonitors

    out: dict[str, Any] = {"name": "ros.monitor_joints_per_sample",
                           "target": f"<= {JOINTS_TARGET_US:g} us CPU per joint-sample "
                                     "(decode + detector updates)"}
    worst = 0.0
    rng = np.random.default_rng(11)
    for n in JOINT_COUNTS:
        names = [f"joint_{i}" for i in range(n)]
        msg = JointState(name=names, position=[0.0] * n, velocity=[0.0] * n, effort=[0.0] * n)
        fields = [("i", "header.stamp.sec"), ("I", "header.stamp.nanosec"),
                  *[("d", f"position[{i}]") for i in range(n)]]
        tpl = CdrTemplate(msg, fields)
        messages = max(1, samples // n)
        phase = rng.uniform(0, 1, size=n)
        noise = rng.normal(scale=2e-5, size=(4096, n))
        decode = JointStateDecoder()
        mon = JointMonitors(names, detector=NODE_DETECTOR_DEFAULTS)
        on_message = mon.on_message
        cpu = 0.0
        batch = 2000
        for b0 in range(0, messages, batch):
            k = np.arange(b0, min(b0 + batch, messages))
            ph = np.mod(k[:, None] * 0.005 / 0.37 + phase[None, :], 1.0)
            x = 1.0 + np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0],
                                [-0.01, 0.01, 0.01, -0.01, -0.01]) + noise[k % 4096]
            packed = [tpl.pack(int(kk) // 200, (int(kk) % 200) * 5_000_000, *row)
                      for kk, row in zip(k.tolist(), x.tolist(), strict=True)]
            t0 = time.process_time()
            for kk, data in enumerate(packed, start=b0):
                sec, nsec, nm, pos, vel, _ = decode(data)
                on_message(sec * 1_000_000_000 + nsec, nm, pos, kk * 0.005, vel)
            cpu += time.process_time() - t0
        us = cpu / (messages * n) * 1e6
        worst = max(worst, us)
        out[f"us_per_joint_sample_{n}_joints"] = us
        out[f"us_per_message_{n}_joints"] = cpu / messages * 1e6
        out[f"cycles_detected_{n}_joints"] = sum(d for d, _ in mon.level_keys())
    out.update(ratio=worst / JOINTS_TARGET_US, met=worst <= JOINTS_TARGET_US)
    return out


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [lockstep_vs_pingpong, monitor_core_per_sample,
                                                  monitor_joints_per_sample]


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "echo":
        _echo(fast=len(sys.argv) < 3 or sys.argv[2] == "fast")
    else:
        for bench in BENCHMARKS:
            print(bench.__name__, bench(), flush=True)
