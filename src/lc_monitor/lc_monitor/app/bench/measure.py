"""Benchmarks of the limit-cycle measurement: per-sample cost and bounded memory.

``detector_per_sample`` streams 10^6 samples of a noisy stick-slip-like wave (seeded) through
one :class:`~lc_monitor.measure.LimitCycleDetector`, one ``update`` call per sample as the
online monitor makes them, and reports the CPU time per sample against a target of 10 µs (a
1 kHz ``joint_states`` stream then costs the monitor at most 1 % of a core), plus the
detector's reachable memory after 10^5 and after 10^6 samples (it must not grow).
``hunting_per_sample`` does the same for the :class:`~lc_monitor.hunting.HuntingClassifier`
beside the detector it follows (the monitor core runs both for every sample): the detector's
``update`` calls are timed over the samples (noting where it completes a cycle), then the
classifier's ``update`` calls and its ``end_cycle`` calls at those cycles, alone, side by side;
plus the classifier's memory after 300 and after 2500 cycle ends (it must not grow).
``batch_200s`` times ``measure_limit_cycle`` on a 200 s run sampled at 200 Hz.
``joints_memory`` streams 10^6 messages of 6 joints through
:class:`~lc_monitor.monitor.joints.JointMonitors` (the monitor node's per-joint container) and
reports its reachable memory along the way (it must not grow).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from lc_monitor.hunting import HuntingClassifier
from lc_monitor.measure import LimitCycleDetector, measure_limit_cycle

N_SAMPLES = 1_000_000
TARGET_US_PER_SAMPLE = 10.0


def _signal(n: int, dt: float, seed: int = 0) -> tuple[list[float], list[float]]:
    """Noisy trapezoid wave (stick plateaus, slip ramps), period 0.37 s, as Python floats."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    ph = np.mod(t / 0.37, 1.0)
    x = 1.0 + np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0], [-0.01, 0.01, 0.01, -0.01, -0.01])
    x += 2e-5 * rng.normal(size=n)
    return t.tolist(), x.tolist()


def deep_size(obj: object, seen: set[int] | None = None) -> int:
    """Bytes reachable from ``obj`` (containers, dataclasses and slotted objects followed)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, type):
        return 0
    seen.add(id(obj))
    size = sys.getsizeof(obj)
    if isinstance(obj, dict):
        size += sum(deep_size(k, seen) + deep_size(v, seen) for k, v in obj.items())
    elif isinstance(obj, list | tuple | deque | set):
        size += sum(deep_size(v, seen) for v in obj)
    else:
        if hasattr(obj, "__dict__"):
            size += deep_size(vars(obj), seen)
        for name in getattr(type(obj), "__slots__", ()):
            size += deep_size(getattr(obj, name, None), seen)
    return size


def detector_per_sample(n: int = N_SAMPLES) -> dict[str, Any]:
    """CPU time per ``update`` over a long stream, and memory before/after."""
    t, x = _signal(n, 0.001)
    det = LimitCycleDetector()
    update = det.update
    split = n // 10
    start = time.process_time()
    for k in range(split):
        update(t[k], x[k])
    mem_early = deep_size(det)
    for k in range(split, n):
        update(t[k], x[k])
    cpu = time.process_time() - start
    mem_late = deep_size(det)
    us = cpu / n * 1e6
    res = det.result()
    return {
        "name": "detector_per_sample",
        "target": f"<= {TARGET_US_PER_SAMPLE:g} us CPU per sample, memory not growing",
        "samples": n,
        "us_per_sample": us,
        "ratio": us / TARGET_US_PER_SAMPLE,
        "memory_bytes_after_1e5": mem_early,
        "memory_bytes_after_1e6": mem_late,
        "cycles_seen": det.total_cycles,
        "detected": res.detected,
        "met": us <= TARGET_US_PER_SAMPLE and mem_late <= mem_early + 512,
    }


def hunting_per_sample(n: int = N_SAMPLES) -> dict[str, Any]:
    """CPU time per sample of the hunting classifier, beside the detector's, and its memory."""
    t, x = _signal(n, 0.001)
    det = LimitCycleDetector()
    update = det.update
    at: dict[int, Any] = {}  # sample index -> the cycle it completed
    start = time.process_time()
    for k in range(n):
        update(t[k], x[k])
        if det.total_cycles != len(at):
            at[k] = det.history[-1]
    det_cpu = time.process_time() - start
    clf = HuntingClassifier()
    up, end = clf.update, clf.end_cycle
    mem: list[int] = []
    start = time.process_time()
    for k in range(n):
        up(t[k], x[k])
        c = at.get(k)
        if c is not None:
            end(c)
            if len(mem) < 2 and clf.total_cycles in (300, 2500):
                pause = time.process_time()
                mem.append(deep_size(clf))
                start += time.process_time() - pause  # not the classifier's time
    cpu = time.process_time() - start
    us, det_us = cpu / n * 1e6, det_cpu / n * 1e6
    verdicts = [v.verdict for v in clf.history]
    return {
        "name": "hunting_per_sample",
        "target": f"classifier <= {TARGET_US_PER_SAMPLE:g} us CPU per sample (with its "
                  "per-cycle work), memory not growing",
        "samples": n,
        "cycles": clf.total_cycles,
        "hunting_us_per_sample": us,
        "detector_us_per_sample": det_us,
        "hunting_over_detector": us / det_us,
        "ratio": us / TARGET_US_PER_SAMPLE,
        "memory_bytes_after_300_cycles": mem[0],
        "memory_bytes_after_2500_cycles": mem[1],
        "verdict": verdicts[-1],
        "met": us <= TARGET_US_PER_SAMPLE and mem[1] <= mem[0] + 1024,
    }


def batch_200s() -> dict[str, Any]:
    """``measure_limit_cycle`` on 200 s at 200 Hz (what ``lcsim simulate`` measures)."""
    n = 40_001
    t, x = _signal(n, 0.005, seed=1)
    ta, xa = np.asarray(t), np.asarray(x)
    start = time.perf_counter()
    res = measure_limit_cycle(ta, xa)
    seconds = time.perf_counter() - start
    return {
        "name": "batch_200s",
        "target": "measure a 200 s, 200 Hz run (reported; no fixed goal in the issue)",
        "samples": n,
        "seconds": seconds,
        "detected": res.detected,
    }


JOINTS_MESSAGES = 1_000_000
JOINTS = 6


def joints_memory(messages: int = JOINTS_MESSAGES) -> dict[str, Any]:
    """Reachable memory of JointMonitors over a long 6-joint stream (seeded noisy cycles)."""
    from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS
    from lc_monitor.monitor.joints import JointMonitors

    names = tuple(f"joint_{i}" for i in range(JOINTS))
    mon = JointMonitors(list(names), detector=NODE_DETECTOR_DEFAULTS)
    rng = np.random.default_rng(7)
    noise = rng.normal(scale=2e-5, size=(4096, JOINTS))
    phase = rng.uniform(0, 1, size=JOINTS)
    on_message = mon.on_message
    sizes: dict[int, int] = {}
    checkpoints = {messages // 10 * i for i in range(1, 11)}
    batch = 10_000
    start = time.process_time()
    for b0 in range(0, messages, batch):
        k = np.arange(b0, min(b0 + batch, messages))
        ph = np.mod(k[:, None] * 0.005 / 0.37 + phase[None, :], 1.0)
        x = (1.0 + np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0], [-0.01, 0.01, 0.01, -0.01, -0.01])
             + noise[k % 4096]).tolist()
        for kk, row in zip(k.tolist(), x, strict=True):
            on_message(kk * 5_000_000, names, row, kk * 0.005)
        done = b0 + len(k)
        if done in checkpoints:
            sizes[done] = deep_size(mon)
    cpu = time.process_time() - start
    first = sizes[min(sizes)]
    return {
        "name": "joints_memory",
        "target": f"memory of {JOINTS} joints' monitors not growing over {messages:g} messages",
        "messages": messages,
        "joint_samples": messages * JOINTS,
        "memory_bytes_first": first,
        "memory_bytes_max": max(sizes.values()),
        "memory_bytes_last": sizes[max(sizes)],
        "memory_bytes_at": sizes,
        "us_per_joint_sample": cpu / (messages * JOINTS) * 1e6,
        "met": max(sizes.values()) <= 1.1 * first,
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [detector_per_sample, hunting_per_sample,
                                                  batch_200s, joints_memory]
