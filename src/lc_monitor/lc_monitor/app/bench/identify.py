"""Benchmark of ``lcsim identify``: a 200 s hunting record at 200 Hz identified from its bag.

The record: the canudas1995 loop (p=3, i=4, d=6, unit mass) with static Stribeck friction
(F_c = 1, F_s = 1.5, v_s = 1e-3, sigma = 0.4), simulated in-process, position noise 1e-5 m
(seeded), written as a bag with velocity and effort. Timed: reading the bag and the
identification with the default bootstrap, as ``lcsim identify BAG --no-check`` does; the
closed-loop check (one orbit search) is timed apart. The numba kernels are compiled before
the timing (their cache makes that a load after the first run).
"""

from __future__ import annotations

import copy
import tempfile
import time
from pathlib import Path
from typing import Any

TARGET_S = 10.0
TRUTH = {"m": 1.0, "F_c": 1.0, "F_s": 1.5, "v_s": 0.001, "sigma2": 0.4}


def identify_200s_bag(duration: float = 200.0) -> dict[str, Any]:
    """Wall time of bag -> estimates for ``duration`` s at 200 Hz, and the errors reached."""
    import numpy as np
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from lc_monitor.identify import closed_loop_check, identified_sections, identify
    from lc_monitor.monitor.offline import analyze_bag
    from lc_monitor.recording.writer import BagRecorder
    from lc_monitor.scenario import load_scenario, scenario_from_sections
    from lc_monitor.simulate import simulate

    sec = copy.deepcopy(load_scenario("canudas1995").sections)
    sec["plant"]["ros__parameters"]["friction"] = {"model": "stribeck", "F_c": 1.0, "F_s": 1.5,
                                                   "v_s": 0.001, "sigma": 0.4}
    scen = scenario_from_sections(sec, "bench-stribeck")
    run = simulate(scen, duration)
    x = run.x + np.random.default_rng(1).normal(0.0, 1e-5, run.x.size)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        with BagRecorder(bag, scenario_yaml=scen.to_yaml()) as rec:
            cid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            msg = JointState()
            msg.name = ["joint1"]
            for k in range(len(run.t)):
                ns = int(run.stamp_ns[k])
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
                msg.position, msg.velocity = [float(x[k])], [float(run.v[k])]
                msg.effort = [float(run.u[k])]
                rec.write(cid, serialize_message(msg), ns)
        identify(run.t[:4000], x[:4000], run.u[:4000], run.v[:4000], bootstrap=0)  # compile
        t0 = time.perf_counter()
        res = analyze_bag(bag, predict=False)
        t_read = time.perf_counter() - t0
        ident = identify(res.t, res.x, res.effort, res.v)
        total = time.perf_counter() - t0
    t1 = time.perf_counter()
    chk = closed_loop_check(scenario_from_sections(identified_sections(
        ident, scen.sections, control_period=scen.control_period, joint_name="joint1"), "b"),
        run.t, x)
    t_check = time.perf_counter() - t1
    errors = {f"{k}_rel_error": (ident.estimates[k].value / v - 1.0
                                 if ident.estimates[k].value is not None else None)
              for k, v in TRUTH.items()}
    return {
        "name": "identify_200s_bag",
        "target": f"a {duration:g} s record at 200 Hz identified in <= {TARGET_S:g} s",
        "samples": ident.samples,
        "wall_time": total,
        "read_time": t_read,
        "identify_time": total - t_read,
        "closed_loop_check_time": t_check,
        **errors,
        "orbit_amplitude_rel_error": chk.get("amplitude_rel_error"),
        "orbit_period_rel_error": chk.get("period_rel_error"),
        "nrmse_holdout": ident.nrmse_holdout,
        "met": total <= TARGET_S,
    }


BENCHMARKS = (identify_200s_bag,)
