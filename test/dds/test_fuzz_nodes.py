"""DDS fuzz: seeded live parameter sets and malformed messages against running nodes.

One lifetime of plant, pid and monitor in lock-step. Several hundred generated parameter sets
(valid and invalid: wrong types, tiny/huge/non-finite floats, wrong keys, read-only keys,
multi-parameter atomic sets) go through the ``set_parameters`` services; malformed
``joint_states``, ``joint_commands`` and ``reference`` messages are published beside the loop's
own traffic. Every set must be accepted or rejected with a reason; afterwards every node must be
alive and still answering its parameter service, everything the nodes published must be finite
and no log may hold a traceback.
"""

from __future__ import annotations

import math
import random
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from lc_monitor.app.launcher import STATE_QOS_DEPTH, node_sections
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds

SEED = 20261215
N_SETS = 240
NODES = ("plant", "pid", "monitor")
# Kept out of the fuzz: "predict" would start DF-table computations that take minutes of CPU on
# the shared machine (the worker is a separate, crash-tolerant process).
SKIP = {"predict"}
TINY_HUGE = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e-12, 1e12, 1e300, 1e308, -1e308,
             math.nan, math.inf, -math.inf, -1.0]
WRONG_KEYS = ["no_such_param", "friction.no_such_key", "Mass", "detector.no_such", "p.i", "",
              "hunting.no_such"]
# Values of the monitor's model and reference parameters worth trying besides the generic ones
# (the test adds a valid and a bad model file).
STRING_OPTIONS = {
    "reference_type": ["joint_state", "float64"],
    "reference_topic": ["reference", "joint_states", "joint_commands", "~/ref", "a//b", "1x"],
    "reference_joint": ["joint1", "elbow"],
    "plant_node": ["plant", "/x/plant", "1bad"],
    "controller_node": ["pid", "/pid", "a b"],
}
ARRAY_OPTIONS = [[], [""], ["jtc"], ["/arm/jtc", "pid_controller"], ["1bad"], ["joint1"],
                 ["joint1=revolute"], ["a", "a"]]


def _wait(dds, fut, what: str, timeout: float = 120.0) -> Any:
    # generous: the lock-step plant's back-pressure (a reader behind on /joint_states) holds
    # its executor, so its parameter services answer only once the reader caught up; under two
    # busy cores a 30 s wait once ran out in a fresh-clone make test
    assert dds.spin_until(fut.done, timeout), f"{what} timed out\n{dds.logs()}"
    return fut.result()


def _value(rng: random.Random, kind: int, current: Any, name: str) -> Any:
    """A value for a parameter of type ``kind``: mostly its own type, sometimes a wrong one."""
    if kind == ParameterType.PARAMETER_STRING_ARRAY and rng.random() >= 0.12:
        return rng.choice([*ARRAY_OPTIONS, list(current or [])])
    if rng.random() < 0.12:  # a wrong type
        return rng.choice(["text", 3, True, [1.0, 2.0], 2.5, ["a"]])
    if kind == ParameterType.PARAMETER_DOUBLE:
        r = rng.random()
        if r < 0.35 and isinstance(current, float) and math.isfinite(current):
            return current * rng.choice([0.5, 0.9, 1.1, 2.0]) + rng.choice([0.0, 0.01])
        if r < 0.5:
            return rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-15, 15)
        return rng.choice(TINY_HUGE)
    if kind == ParameterType.PARAMETER_INTEGER:
        return rng.choice([0, 1, 2, 3, -1, 10**9, 2**62, -(2**62)])
    if kind == ParameterType.PARAMETER_BOOL:
        return rng.choice([True, False])
    if kind == ParameterType.PARAMETER_STRING:
        options = ["", "bogus", "ü", str(current)]
        if name == "friction.model":
            options += ["coulomb", "stribeck", "karnopp", "dahl", "lugre", "gms", "paper"]
        if name in ("joint_type", "clock_mode", "antiwindup_strategy", "derivative_on"):
            options += ["revolute", "realtime", "back_calculation", "conditional_integration",
                        "error", "measurement"]
        options += STRING_OPTIONS.get(name, [])
        return rng.choice(options)
    return rng.choice([*TINY_HUGE, "text"])


def _joint_state(ns: int, names: list[str], pos: list[float], vel: list[float],
                 eff: list[float]) -> JointState:
    msg = JointState(name=names, position=pos, velocity=vel, effort=eff)
    msg.header.frame_id = "fuzz"
    sec, nsec = divmod(ns, 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nsec)
    return msg


def _bad_messages(joint: str, last_ns: int) -> list[JointState]:
    """The shapes of malformed JointState a node must survive (issue 12, item 2)."""
    big = [f"j{i}" for i in range(100)]
    ours = list(big)
    ours[57] = joint
    out = [
        _joint_state(0, [], [], [], []),                            # 0 joints, zero stamp
        _joint_state(last_ns, big, [0.1] * 100, [0.0] * 100, [1.0] * 100),  # 100, not ours
        _joint_state(last_ns, ours, [1e308] * 100, [1e308] * 100, [1e308] * 100),
        _joint_state(last_ns, [joint], [1.0, 2.0], [], [3.0, 4.0]),  # mismatched lengths
        _joint_state(last_ns, [joint], [], [], []),                  # empty arrays
        _joint_state(last_ns, [], [1.0], [1.0], [1.0]),              # arrays without names
        _joint_state(last_ns, ["elbow"], [0.5], [0.5], [0.5]),       # wrong joint name
    ]
    for bad in (math.nan, math.inf, -math.inf, 1e308, -1e308):
        out.append(_joint_state(last_ns, [joint], [bad], [0.0], [bad]))
        out.append(_joint_state(last_ns, [joint], [0.0], [bad], [bad]))
    for ns in (0, 0, last_ns, last_ns, max(last_ns - 10_000_000, 0), 1, 10**18):
        out.append(_joint_state(ns, [joint], [0.01], [0.0], [0.5]))  # zero/dup/back/future
    return out


def test_fuzz_parameters_and_messages_no_node_dies(dds):
    rng = random.Random(SEED)
    sc = load_scenario("paper-lugre")
    sections = node_sections(sc.sections, duration=None, subscribers=2)
    sections["monitor"]["predict"] = False
    # the monitor also follows our PID's reference topic (the fuzz publishes bad ones there)
    sections["monitor"].update(reference_topic="reference", reference_type="float64")
    good, bad = dds.tmp / "model.yaml", dds.tmp / "bad_model.yaml"
    good.write_text("/**/plant:\n  ros__parameters:\n    joint_name: joint1\n    mass: 2.0\n"
                    "    friction: {model: coulomb, F_c: 0.5}\n")
    bad.write_text(good.read_text().replace("mass:", "maas:"))
    STRING_OPTIONS["model_file"] = [str(good), str(bad), str(dds.tmp / "missing.yaml")]
    params = dds.params(sections)
    obs = dds.node("fuzzer")
    states: list[JointState] = []
    commands: list[JointState] = []
    diags: list[DiagnosticArray] = []
    obs.create_subscription(JointState, "joint_states", states.append, STATE_QOS_DEPTH)
    obs.create_subscription(JointState, "joint_commands", commands.append, STATE_QOS_DEPTH)
    obs.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 100)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub_state = obs.create_publisher(JointState, "joint_states", qos)
    pub_cmd = obs.create_publisher(JointState, "joint_commands", qos)
    pub_ref = obs.create_publisher(Float64, "reference", qos)
    procs = {
        "monitor": dds.start("monitor", "lc_monitor", "monitor", params),
        "pid": dds.start("pid", "lc_pid", "pid", params),
        "plant": dds.start("plant", "friction_plant", "plant", params),
    }
    clients = {n: AsyncParameterClient(obs, n) for n in NODES}
    assert dds.spin_until(lambda: all(c.services_are_ready() for c in clients.values())
                          and len(states) > 20 and len(commands) > 20 and diags, 120.0), \
        dds.logs()

    # what each node has, with its type
    declared: dict[str, dict[str, tuple[int, Any]]] = {}
    for n, c in clients.items():
        names = list(_wait(dds, c.list_parameters(), f"list {n}").result.names)
        values = _wait(dds, c.get_parameters(names), f"get {n}").values
        declared[n] = {k: (v.type, parameter_value_to_python(v))
                       for k, v in zip(names, values, strict=True) if k not in SKIP}
    joint = declared["plant"]["joint_name"][1]

    # the sets of issue 12: built as a whole, the plant refuses them, naming key and value
    if "friction.Z_b" in declared["plant"]:
        paper = Parameter("friction.model", value="paper")  # the model that uses Z_b
        for change in ([paper, Parameter("friction.Z_b", value=5e-324)],
                       [paper, Parameter("mass", value=1e308),
                        Parameter("friction.Z_b", value=5e-324)]):
            res = _wait(dds, clients["plant"].set_parameters_atomically(change), "set").result
            assert not res.successful and "friction.Z_b=5e-324" in res.reason, res.reason
    fut = clients["plant"].set_parameters_atomically([Parameter("substep", value=1e-9)])
    res = _wait(dds, fut, "set").result
    assert not res.successful and "substep" in res.reason, res.reason

    tried = accepted = rejected = without_reason = 0
    reasons: dict[str, str] = {}
    for k in range(N_SETS):
        node = NODES[k % 3]
        keys = list(declared[node])
        size = rng.choice([1, 1, 1, 2, 3])
        changes = []
        for _ in range(size):
            if rng.random() < 0.08:
                name = rng.choice(WRONG_KEYS)
                kind, current = ParameterType.PARAMETER_DOUBLE, 1.0
            else:
                name = rng.choice(keys)
                kind, current = declared[node][name]
            changes.append(Parameter(name, value=_value(rng, kind, current, name)))
        client = clients[node]
        if size > 1 and rng.random() < 0.5:
            results = [_wait(dds, client.set_parameters_atomically(changes), "atomic set").result]
        else:
            results = list(_wait(dds, client.set_parameters(changes), "set").results)
        for res in results:
            tried += 1
            if res.successful:
                accepted += 1
            else:
                rejected += 1
                without_reason += not res.reason
                reasons.setdefault(res.reason.split(",")[0][:60], res.reason)
        if k % 40 == 39:  # malformed traffic now and then, while the loop runs
            last_ns = max((s.header.stamp.sec * 10**9 + s.header.stamp.nanosec
                           for s in states[-5:]), default=0)
            for msg in _bad_messages(joint, last_ns):
                pub_state.publish(msg)
                pub_cmd.publish(msg)
            for val in (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324):
                pub_ref.publish(Float64(data=val))
            dds.spin_for(0.2)

    print(f"fuzz: {tried} parameter results, {accepted} accepted, {rejected} rejected "
          f"({without_reason} without reason); {len(reasons)} kinds of reason, e.g.")
    for text in list(reasons.values())[:12]:
        print("   ", text[:160])
    assert tried >= 200 and accepted > 0 and rejected > 0
    assert without_reason == 0
    # every node alive and still answering its parameter service
    for n, c in clients.items():
        assert procs[n].alive(), f"{n} died\n{dds.logs()}"
        got = _wait(dds, c.get_parameters(["use_sim_time"]), f"final get {n}", 60.0)
        assert len(got.values) == 1, n
    # the monitor still publishes its status
    seen = len(diags)
    assert dds.spin_until(lambda: len(diags) > seen, 60.0), dds.logs()
    for n, p in procs.items():
        assert p.alive(), f"{n} died\n{dds.logs()}"
    # what the plant and the controller published stayed finite (ours carry frame_id "fuzz")
    plant_out = [m for m in states if m.header.frame_id != "fuzz"]
    pid_out = [m for m in commands if m.header.frame_id != "fuzz"]
    assert plant_out and pid_out
    for m in plant_out:
        assert m.name == [joint] and all(
            math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)), m
    for m in pid_out:
        assert m.name == [joint] and len(m.effort) == 1 and math.isfinite(m.effort[0]), m
    logs = {n: dds.log_of(p) for n, p in procs.items()}
    for n, text in logs.items():
        assert "Traceback" not in text, f"{n}:\n{text[-3000:]}"
