"""Benchmarks of the plant: cost of one control period, and a 200 s closed loop vs scipy LSODA.

``plant_step_cost`` times ``Plant.step`` over one 0.005 s control period (the lock-step unit of
the ROS plant node) for several models at the default substep; a DDS round trip costs ~0.4 ms
(docs/ROS-NOTES), and the target is ten times less.

``lugre_vs_lsoda`` runs the sampled-PID loop ``u = p e + i int(e) - d v`` (p=3, i=4, d=6, x_ref=1,
control period 0.005 s, u held between samples) with LuGre friction for 200 s, once with our
``Plant`` and once with ``scipy.integrate.solve_ivp`` (LSODA, rtol 1e-8, atol 1e-10,
max_step 0.01, restarted at every control period because u jumps there), in the same process.
Accuracy is matched against a tight reference (our plant at 1/16 of the default substep): both
hunting amplitudes (half peak-to-peak over the last 100 s) must lie within 0.1 % of it. The
ratio reported is LSODA wall time / ours; the target is >= 30.

``multi_joint_step_cost`` is the per-sample CPU of the lock-step loop's two nodes without DDS, for
N = 1, 3 and 6 joints (the shipped ``arm``'s joints, cycled): the plant's side (pack the
JointState of every joint, decode the command, :class:`~friction_plant.lockstep.Stepper` steps
every joint's plant) and the controller's (decode the state, :class:`~lc_pid.pid.JointsPid`,
pack the command), one sample after the other, best of three blocks. It prints microseconds per
step, the part of it the physics (``Plant.step``) takes, and the rest per joint; the target is
that 6 joints cost less than one DDS round trip (~400 us), so the loop stays DDS-bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from friction_plant.models import make_model, warm_up
from friction_plant.plant import DEFAULT_SUBSTEP, Plant, PlantParams

CONTROL_PERIOD = 0.005
STEP_TARGET_S = 0.04e-3  # ten times below a DDS round trip (~0.4 ms)
RATIO_TARGET = 30.0
GAINS = (3.0, 4.0, 6.0)

# The two LuGre loops of the scenarios: canudas1995 and paper-lugre.
LUGRE_CASES: dict[str, dict[str, float]] = {
    "canudas1995": {
        "sigma0": 1e5, "sigma1": math.sqrt(1e5), "sigma2": 0.4, "F_c": 1.0, "F_s": 1.5,
        "v_s": 1e-3,
    },
    "paper-lugre": {
        "sigma0": math.pi * 1.0 / (2 * 1e-3), "sigma1": 100.0, "sigma2": 0.0, "F_c": 0.6,
        "F_s": 1.0, "v_s": 0.01,
    },
}


def _amplitude(x: np.ndarray) -> float:
    tail = x[len(x) // 2 :]
    return 0.5 * float(np.ptp(tail))


def run_ours(params: dict[str, float], duration: float, substep: float) -> np.ndarray:
    """Sampled PID + our Plant; positions at the samples."""
    p, i, d = GAINS
    plant = Plant(PlantParams(mass=1.0, substep=substep), make_model("lugre", **params))
    n = round(duration / CONTROL_PERIOD)
    xs = np.empty(n)
    x = v = integ = 0.0
    for k in range(n):
        e = 1.0 - x
        u = p * e + i * integ - d * v
        integ += e * CONTROL_PERIOD
        s = plant.step(u, CONTROL_PERIOD)
        x, v = s.x, s.v
        xs[k] = x
    return xs


def run_lsoda(params: dict[str, float], duration: float) -> np.ndarray:
    """The same sampled-PID loop, LuGre ODE integrated by scipy LSODA between samples."""
    from scipy.integrate import solve_ivp

    s0, s1, s2 = params["sigma0"], params["sigma1"], params["sigma2"]
    F_c, F_s, v_s = params["F_c"], params["F_s"], params["v_s"]

    def rhs(t: float, y: np.ndarray, u: float) -> list[float]:
        _x, v, z = y
        g = F_c + (F_s - F_c) * math.exp(-((v / v_s) ** 2))
        dz = v - s0 * abs(v) * z / g
        F = s0 * z + s1 * dz + s2 * v
        return [v, u - F, dz]

    p, i, d = GAINS
    n = round(duration / CONTROL_PERIOD)
    xs = np.empty(n)
    y = np.zeros(3)
    integ = 0.0
    for k in range(n):
        e = 1.0 - y[0]
        u = p * e + i * integ - d * y[1]
        integ += e * CONTROL_PERIOD
        t0 = k * CONTROL_PERIOD
        sol = solve_ivp(
            rhs, (t0, t0 + CONTROL_PERIOD), y, method="LSODA", rtol=1e-8, atol=1e-10,
            max_step=0.01, args=(u,),
        )
        y = sol.y[:, -1]
        xs[k] = y[0]
    return xs


def plant_step_cost() -> dict[str, Any]:
    """Wall time of one 0.005 s ``Plant.step`` at the default substep, per model."""
    first_call = warm_up()
    out: dict[str, Any] = {
        "name": "plant_step_cost",
        "target": f"Plant.step over one {CONTROL_PERIOD} s control period <= "
                  f"{STEP_TARGET_S * 1e3:.2f} ms (a DDS round trip is ~0.4 ms)",
        "substep": DEFAULT_SUBSTEP,
        "warm_up_s": first_call,
    }
    worst = 0.0
    for name, u_amp in (("lugre", 1.6), ("paper", 1.1), ("gms", 1.6), ("stribeck", 1.6)):
        plant = Plant(PlantParams(mass=1.0), make_model(name))
        n = 2000
        costs = []
        for rep in range(3):  # best of three blocks (load from other processes only adds time)
            t0 = time.perf_counter()
            for k in range(rep * n, (rep + 1) * n):
                plant.step(u_amp * math.sin(k * 0.01), CONTROL_PERIOD)
            costs.append((time.perf_counter() - t0) / n)
        cost = min(costs)
        out[f"{name}_ms"] = cost * 1e3
        worst = max(worst, cost)
    out["worst_ms"] = worst * 1e3
    out["ratio_vs_target"] = STEP_TARGET_S / worst
    out["met"] = bool(worst <= STEP_TARGET_S)
    return out


def _vs_lsoda(case: str, duration: float = 200.0) -> dict[str, Any]:
    params = LUGRE_CASES[case]
    warm_up()
    run_ours(params, 1.0, DEFAULT_SUBSTEP)
    # best of three: on a shared machine other load only ever adds time (LSODA runs ~50x
    # longer, so one run of it already averages such noise out)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        ours = run_ours(params, duration, DEFAULT_SUBSTEP)
        times.append(time.perf_counter() - t0)
    ours_s = min(times)
    t0 = time.perf_counter()
    lsoda = run_lsoda(params, duration)
    lsoda_s = time.perf_counter() - t0
    ref = run_ours(params, duration, DEFAULT_SUBSTEP / 16)
    a_ref, a_ours, a_lsoda = _amplitude(ref), _amplitude(ours), _amplitude(lsoda)
    err_ours = abs(a_ours - a_ref) / a_ref
    err_lsoda = abs(a_lsoda - a_ref) / a_ref
    ratio = lsoda_s / ours_s
    return {
        "name": f"{case}_vs_lsoda",
        "target": f"200 s sampled-PID LuGre loop >= {RATIO_TARGET:.0f}x faster than solve_ivp "
                  "LSODA (rtol 1e-8, atol 1e-10, max_step 0.01), both amplitudes within 0.1 % "
                  "of a tight reference (ours at substep/16)",
        "duration_s": duration,
        "substep": DEFAULT_SUBSTEP,
        "ours_s": ours_s,
        "ours_runs_s": times,
        "lsoda_s": lsoda_s,
        "amplitude_ref": a_ref,
        "amplitude_ours_rel_err": err_ours,
        "amplitude_lsoda_rel_err": err_lsoda,
        "ratio": ratio,
        "ratio_vs_target": ratio / RATIO_TARGET,
        "met": bool(ratio >= RATIO_TARGET and err_ours < 1e-3 and err_lsoda < 1e-3),
    }


def paper_lugre_vs_lsoda() -> dict[str, Any]:
    """``paper-lugre`` loop: our plant vs LSODA, 200 s, same run."""
    return _vs_lsoda("paper-lugre")


def canudas1995_vs_lsoda() -> dict[str, Any]:
    """``canudas1995`` loop: our plant vs LSODA, 200 s, same run."""
    return _vs_lsoda("canudas1995")


MULTI_JOINT_COUNTS = (1, 3, 6)
MULTI_JOINT_TARGET_US = 400.0  # one DDS round trip (docs/ROS-NOTES): the loop stays DDS-bound


def multi_joint_step_cost(steps: int = 2000) -> dict[str, Any]:
    """Per-sample CPU of the plant and PID nodes' work for N joints, without DDS [us/step]."""
    from friction_plant.cdr import JointStateDecoder, joint_state_template
    from friction_plant.lockstep import STARTUP_SETTLE, NodeConfig, Stepper
    from lc_monitor.scenario import load_scenario_file
    from lc_pid.pid import JointPid, JointsPid

    warm_up()
    loops = list(load_scenario_file("arm").joints.values())
    period = loops[0].control_period
    out: dict[str, Any] = {
        "name": "multi_joint_step_cost",
        "target": f"one lock-step sample of both nodes' work (no DDS) for "
                  f"{MULTI_JOINT_COUNTS[-1]} joints <= {MULTI_JOINT_TARGET_US:.0f} us "
                  "(one DDS round trip)",
        "joints_from": "arm scenario, cycled",
    }
    for n in MULTI_JOINT_COUNTS:
        chosen = [loops[k % len(loops)] for k in range(n)]
        names = tuple(f"j{k}" for k in range(n))
        best = physics = float("inf")
        for _ in range(3):  # best of three blocks: other load on the machine only adds time
            wall = [0.0]  # the stepper's wall clock: only start-up settling reads it
            cfg = NodeConfig(control_period=period, x0=0.0, v0=0.0, joint_name=names[0],
                             clock_mode="lockstep", command_timeout=0.0, lockstep_timeout=0.0,
                             publish_friction=False, wait_for_subscribers=0, end_time=0.0,
                             joints=names if n > 1 else ())
            stepper = Stepper(cfg, [lp.make_plant() for lp in chosen],
                              clock=lambda w=wall: w[0])
            stepper.tick(lambda: True)
            wall[0] = STARTUP_SETTLE + 1.0
            stepper.tick(lambda: True)
            pid = JointsPid([JointPid(lp.make_pid(), j, lp.setpoint)
                             for lp, j in zip(chosen, names, strict=True)])
            state_cdr, cmd_cdr = joint_state_template(names), joint_state_template(
                names, ("effort",))
            decode_state, decode_cmd = JointStateDecoder(), JointStateDecoder()
            t0 = time.perf_counter()
            for _k in range(steps):
                sec, nsec = divmod(stepper.stamp_ns(), 1_000_000_000)
                sts = [p.state for p in stepper.plants]
                data = state_cdr.pack(sec, nsec, *[s.x for s in sts], *[s.v for s in sts],
                                      *stepper.applied)
                s2, n2, nm, pos, vel, _ = decode_state(data)
                us = pid.update(s2 * 1_000_000_000 + n2, nm, pos, vel)
                assert us is not None
                s3, n3, nm3, _, _, eff = decode_cmd(cmd_cdr.pack(s2, n2, *us))
                assert stepper.command(s3 * 1_000_000_000 + n3, nm3, eff)
            best = min(best, (time.perf_counter() - t0) / steps)
            plants = [lp.make_plant() for lp in chosen]
            t0 = time.perf_counter()
            for _k in range(steps):
                for p in plants:
                    p.step(0.5, period)
            physics = min(physics, (time.perf_counter() - t0) / steps)
        out[f"n{n}_us_per_step"] = best * 1e6
        out[f"n{n}_physics_us_per_step"] = physics * 1e6
        out[f"n{n}_rest_us_per_joint"] = (best - physics) * 1e6 / n
    worst = out[f"n{MULTI_JOINT_COUNTS[-1]}_us_per_step"]
    out["ratio_vs_target"] = MULTI_JOINT_TARGET_US / worst
    out["met"] = bool(worst <= MULTI_JOINT_TARGET_US)
    return out


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [
    plant_step_cost,
    paper_lugre_vs_lsoda,
    canudas1995_vs_lsoda,
    multi_joint_step_cost,
]
