"""The ``monitor`` node: online limit-cycle detection and prediction (ROS plumbing only).

Subscribes ``joint_states`` (our joint chosen by ``joint_name``) and ``/parameter_events``;
fetches the plant's and the controller's parameters over their parameter services at start-up;
runs :class:`lc_monitor.monitor.core.MonitorCore`. Publishes

- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): level OK (no cycle) or WARN (a sustained
  cycle, one-line message), key/values from :func:`~lc_monitor.monitor.core.status_key_values`
  (measured and predicted amplitude, period, frequency, stability, method, reliability, and
  ``samples`` / ``last_stamp_ns`` for matching with offline analysis). Stamped with the last
  sample's stamp. Sent every ``1 / publish_rate`` s of wall time, and at once when the level
  changes or a new prediction arrives.
- plottable std_msgs/Float64 topics ``~/measured/{amplitude,period,omega}``,
  ``~/predicted/{amplitude,period,omega}`` and ``~/cycle_detected`` (0/1), at the same moments.

Bad samples (undecodable, without our joint, arrays of mismatched lengths, a non-finite or huge
position, a duplicate, backwards or zero stamp: :meth:`MonitorCore.check_sample`) are ignored
with a warning throttled per kind; the on-set callback builds the detector config and the publish
period before accepting a set and rejects it with the reason and the set's values otherwise.

Predictions run in a worker process (a DF table for a new friction model can take seconds to
minutes; the worker keeps its tables, so a gain change is re-predicted in well under a second),
at low CPU priority so the control loop is not starved, and never block sample processing.
"""

from __future__ import annotations

from friction_plant.lifecycle import WarningThrottle, run_node, stop_quietly_while_importing

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import ctypes
import math
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    ParameterEvent,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from friction_plant.cdr import JointStateDecoder
from friction_plant.transport import FastPath
from lc_monitor.measure import LimitCycleDetector
from lc_monitor.monitor.core import (
    NODE_DETECTOR_DEFAULTS,
    MonitorCore,
    MonitorStatus,
    Prediction,
    predict_sections,
    status_key_values,
)

STATE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
# Outputs (wall-clock rate, a few per second): a reader that receives nothing for a while (a
# recorder frozen or starved) loses what the history overwrote. 1000 = minutes at that rate,
# bounded (each status a few hundred bytes).
OUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
EVENTS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
BATCH_SLEEP = 0.01  # s between drains of joint_states (see _spin_batched)
EXECUTOR_TURN = 0.05  # s of wall time between executor turns while samples flow
LEVEL_CHECK_EVERY = 10  # samples between checks for a change of level (cheap, O(cycles))
WARN_THROTTLE = 2.0



def _worker_init() -> None:
    # The launcher stops us with SIGINT to the group; the worker is stopped by us, quietly. It
    # starts with SIGINT blocked (see MonitorNode._schedule), so a SIGINT that arrives while it
    # is still importing cannot print a KeyboardInterrupt traceback into our log.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # The spawned worker re-imports this module, whose import-time SIGTERM handler raises
    # SystemExit: the pool would catch that inside a running prediction and keep the worker
    # alive. A SIGTERM from outside (a launcher) must end it.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # Die with the node: a node killed with SIGKILL (a launcher's last resort) cannot stop its
    # worker, which would otherwise run on as an orphan. Linux only (prctl PR_SET_PDEATHSIG).
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass  # no prctl here: an orphaned worker then ends when its call queue closes
    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:  # died before the request took effect
        os._exit(0)
    try:
        os.nice(10)  # predictions must not starve the lock-step loop on a small machine
    except OSError:
        pass


def _predict(sections: dict[str, Any], name: str, revision: int) -> Prediction:
    return predict_sections(sections, name, revision)


class MonitorNode(Node):
    """Monitor node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("monitor", **kwargs)
        d = self.declare_parameter
        d("joint_name", "joint1", ParameterDescriptor(description="joint to watch"))
        d("plant_node", "plant", ParameterDescriptor(
            description="node whose parameters describe the plant (parameter services)"))
        d("controller_node", "pid", ParameterDescriptor(
            description="node whose parameters describe the PID controller"))
        d("publish_rate", 4.0, ParameterDescriptor(
            description="status publications per second of wall time (plus on every change)",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=100.0, step=0.0)]))
        d("predict", True, ParameterDescriptor(
            description="predict the cycle from the loop model (false: measure only)"))
        for key, val in NODE_DETECTOR_DEFAULTS.items():
            d(f"detector.{key}", val, ParameterDescriptor(
                description=f"LimitCycleDetector {key} (fixed after start-up)", read_only=True))
        det = {k: self.get_parameter(f"detector.{k}").value for k in NODE_DETECTOR_DEFAULTS}
        LimitCycleDetector(**det)  # validate: a bad file stops the node with the reason
        self._core = MonitorCore(detector=det, auto_predict=False)
        self._lock = threading.Lock()   # guards _done (set from the pool's callback thread)
        self._done: list[Prediction] = []
        self._inflight: Future[Prediction] | None = None
        self._pool: ProcessPoolExecutor | None = None
        self._joint = str(self.get_parameter("joint_name").value)
        self._names: tuple[str, ...] | None = None
        self._idx = -1
        self._since_check = 0
        self._decode = JointStateDecoder()
        self._level_detected = False
        self._fetched: set[str] = set()
        self._fetching: set[str] = set()
        self._warned = WarningThrottle(WARN_THROTTLE)

        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUT_QOS)
        self._plots = {name: self.create_publisher(Float64, f"~/{name}", OUT_QOS) for name in (
            "measured/amplitude", "measured/period", "measured/omega", "predicted/amplitude",
            "predicted/period", "predicted/omega", "cycle_detected")}
        self._sub_state = self.create_subscription(JointState, "joint_states",
                                                   self._on_state_raw, STATE_QOS, raw=True)
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_param_event,
                                 EVENTS_QOS)
        self._param_clients = {
            role: AsyncParameterClient(self, str(self.get_parameter(param).value))
            for role, param in (("plant", "plant_node"), ("pid", "controller_node"))}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        rate = float(self.get_parameter("publish_rate").value)
        self._pub_timer = self.create_timer(1.0 / rate, self.publish_status, clock=steady)
        self._work_timer = self.create_timer(0.05, self._on_work, clock=steady)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)

    # ---------------------------------------------------------------- parameters of this node
    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Build what the set configures (the detector config, the publish period) before
        # accepting it: nothing may fail after acceptance.
        try:
            for p in changes:
                if p.name == "joint_name" and not p.value:
                    raise ValueError(f"joint_name must be non-empty, got joint_name={p.value!r}")
                if p.name in ("plant_node", "controller_node") \
                        and p.value != self.get_parameter(p.name).value:
                    raise ValueError(f"{p.name} cannot change while running, "
                                     f"got {p.name}={p.value!r}")
                if p.name == "publish_rate":
                    rate = float(p.value)
                    if not (math.isfinite(rate) and 0.0 < rate):
                        raise ValueError(f"publish_rate must be finite and > 0, "
                                         f"got publish_rate={p.value!r}")
                    int(1e9 / rate)
            det = {k: self.get_parameter(f"detector.{k}").value for k in NODE_DETECTOR_DEFAULTS}
            det.update({p.name.split(".", 1)[1]: p.value for p in changes
                        if p.name.startswith("detector.")})
            LimitCycleDetector(**det)
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False, reason=f"{err} (rejected set: {names})")
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        for p in changes:
            if p.name == "joint_name":
                self._joint, self._names, self._idx = str(p.value), None, -1
            if p.name == "publish_rate":
                self._pub_timer.timer_period_ns = int(1e9 / float(p.value))

    # ---------------------------------------------------------------- the loop's parameters
    def _role_of(self, fq_node: str) -> str | None:
        for role, client in self._param_clients.items():
            target = client.remote_node_name
            fq = target if target.startswith("/") else (
                self.get_namespace().rstrip("/") + "/" + target)
            if fq_node == fq:
                return role
        return None

    def _on_param_event(self, msg: ParameterEvent) -> None:
        role = self._role_of(msg.node)
        if role is None:
            return
        params = {p.name: parameter_value_to_python(p.value)
                  for p in [*msg.new_parameters, *msg.changed_parameters]}
        if params:
            self._core.on_parameters(role, params)
            self._schedule()

    def _fetch(self, role: str) -> None:
        client = self._param_clients[role]
        self._fetching.add(role)

        def got_values(names: list[str], fut: Future) -> None:
            self._fetching.discard(role)
            res = fut.result()
            if res is None:
                return
            values = {n: parameter_value_to_python(v) for n, v in zip(names, res.values,
                                                                       strict=False)}
            self._core.on_parameters(role, values)
            self._fetched.add(role)
            self.get_logger().info(f"fetched {len(values)} parameters of {client.remote_node_name}")
            self._schedule()

        def got_names(fut: Future) -> None:
            res = fut.result()
            if res is None:
                self._fetching.discard(role)
                return
            names = list(res.result.names)
            client.get_parameters(names, callback=lambda f: got_values(names, f))

        client.list_parameters(callback=got_names)

    # ---------------------------------------------------------------- predictions
    def _schedule(self) -> None:
        if not bool(self.get_parameter("predict").value) or self._inflight is not None:
            return
        if len(self._fetched) < len(self._param_clients):
            return  # a loop model needs both nodes' parameters
        req = self._core.prediction_request()
        if req is None:
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_init)
        revision, sections = req
        # The worker process is spawned by submit(): it inherits this thread's signal mask, so
        # it starts with SIGINT blocked until _worker_init ignores it. Ours is restored at once
        # (a SIGINT that came meanwhile is delivered then).
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            fut = self._pool.submit(_predict, sections, "online", revision)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        self._inflight = fut
        cur = self._core.prediction
        if cur.state == "pending":  # say what we wait for; a real old prediction stays shown
            self._core.set_prediction(Prediction(
                state="pending", revision=cur.revision,
                reason="computing (a new friction model's DF table can take minutes)"))

        def done(f: Future) -> None:
            try:
                pred = f.result()
            except Exception as err:  # a worker crash must not kill the node
                pred = Prediction(state="error", reason=f"prediction failed: {err}",
                                  revision=revision)
            with self._lock:
                self._done.append(pred)

        fut.add_done_callback(done)

    def _on_work(self) -> None:
        for role in self._param_clients:
            if role not in self._fetched and role not in self._fetching \
                    and self._param_clients[role].services_are_ready():
                self._fetch(role)
        with self._lock:
            done, self._done = self._done, []
        if done:
            self._inflight = None
            new = False
            for pred in done:
                new |= self._core.set_prediction(pred)
            if new:
                self.publish_status()
            self._schedule()

    # ---------------------------------------------------------------- samples and output
    def _on_state_raw(self, data: bytes) -> None:
        # Raw CDR and a learnt fixed-layout decoder: no message object per sample (the loop's
        # CPU budget: this process shares two cores with the plant and the controller).
        try:
            sec, nsec, names, position, velocity, _ = self._decode(data)
        except ValueError as err:
            self._warn(f"sample ignored: {err}")
            return
        self._sample(sec * 1_000_000_000 + nsec, names, position, velocity)

    def _sample(self, ns: int, names: tuple[str, ...], position: Any, velocity: Any) -> None:
        if names != self._names:
            self._names = names
            self._idx = names.index(self._joint) if self._joint in names else -1
        i = self._idx
        if i < 0:
            self._warn(f"joint_states without joint {self._joint!r}: sample ignored")
            return
        if len(position) != len(names):
            self._warn(f"joint_states with {len(names)} names and {len(position)} positions: "
                       "sample ignored")
            return
        x = position[i]
        why = self._core.check_sample(ns, x)
        if why is not None:
            self._warn(why)
            return
        try:
            # the velocity when the message has one for our joint (offline.py takes the same)
            self._core.on_sample(ns, x, float(velocity[i]) if i < len(velocity) else math.nan)
        except ValueError as err:
            self._warn(f"sample ignored: {err}")
            return
        self._since_check += 1
        if self._since_check >= LEVEL_CHECK_EVERY:
            self._since_check = 0
            if self._core.cycle_detected() != self._level_detected:
                self.publish_status()

    def _warn(self, text: str) -> None:
        if self._warned.due(text, now=time.monotonic()):
            self.get_logger().warning(text)

    def publish_status(self) -> MonitorStatus:
        """Publish the current status on /diagnostics and the plot topics; return it."""
        st = self._core.status()
        self._level_detected = st.detected
        arr = DiagnosticArray()
        if st.last_stamp_ns is not None:
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(st.last_stamp_ns,
                                                                    1_000_000_000)
        ds = DiagnosticStatus(
            level=DiagnosticStatus.WARN if st.level == "WARN" else DiagnosticStatus.OK,
            name=f"lc_monitor: {self._joint}", message=st.message, hardware_id=self._joint)
        ds.values = [KeyValue(key=k, value=v) for k, v in status_key_values(st).items()]
        arr.status = [ds]
        self._pub_diag.publish(arr)
        m, p = st.measured, st.predicted
        for name, val in (("measured/amplitude", m.amplitude), ("measured/period", m.period),
                          ("measured/omega", m.omega), ("predicted/amplitude", p.amplitude),
                          ("predicted/period", p.period), ("predicted/omega", p.omega),
                          ("cycle_detected", 1.0 if st.detected else 0.0)):
            self._plots[name].publish(Float64(data=float(val)))
        return st

    def shutdown_worker(self) -> None:
        """Stop the prediction worker (a running prediction is abandoned)."""
        if self._pool is None:
            return
        # concurrent.futures has no public handle on its worker processes, and waiting for a
        # running prediction (minutes for a new DF table) is what must not happen here.
        # SIGKILL, not SIGTERM: a worker still importing would run the node module's quiet-stop
        # handler and print its SystemExit into our log; the prediction is abandoned anyway.
        procs = list(self._pool._processes.values())
        for proc in procs:
            if proc.is_alive():
                proc.kill()
        for proc in procs:
            proc.join()
        # With the worker gone the pool's manager thread ends at once; waiting for it here
        # leaves nothing for concurrent.futures' exit hook (which would otherwise write to the
        # closed wake-up pipe and print a traceback at interpreter exit).
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None


def executor_turn(executor: Any, *, budget: float = 0.001, limit: int = 8) -> int:
    """Run callbacks that are ready now (at most ``limit``, for about ``budget`` s); return how
    many ran.

    ``spin_once`` runs one callback per call, so a chain such as parameter event -> work timer ->
    publication takes one (paced) turn per link. The bounds matter under sim time: a ``/clock``
    message is ready again at every wait, and each further wait rebuilds the wait set (~0.4 ms).
    """
    from rclpy.executors import ShutdownException, TimeoutException

    end = time.monotonic() + budget
    done = 0
    while done < limit:
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(0.0)
        except (TimeoutException, ShutdownException):
            break
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        handler.result()
        done += 1
        if time.monotonic() >= end:
            break
    return done


def _spin_batched(node: Node, fast: FastPath, *, every: int = 100, idle: float = 0.002,
                  batch: float = BATCH_SLEEP, turn: float = EXECUTOR_TURN) -> None:
    """Spin like :func:`friction_plant.transport.spin_fast`, but drain samples in batches.

    The monitor is off the loop's critical path: after draining what has arrived it sleeps
    ``batch`` s (the writer's deep history keeps every sample), so it wakes a hundred times a
    second instead of once per sample, and leaves the CPU to the plant and the controller. The
    executor (parameter services, timers, parameter events) gets a turn every ``turn`` s: one
    turn rebuilds a wait set over all of the node's entities in Python (~0.4 ms here).
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    next_turn = 0.0
    try:
        while node.context.ok():
            n = 0
            while n < every and fast.poll(idle if n == 0 else 0.0):
                n += 1
            now = time.monotonic()
            if not n or now >= next_turn:
                executor_turn(executor)
                next_turn = now + turn
            if n:
                time.sleep(batch)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``monitor``."""
    run_node("monitor", args, MonitorNode,
             lambda node: _spin_batched(node, FastPath(node, node._sub_state, node._on_state_raw)),
             cleanup=MonitorNode.shutdown_worker)



if __name__ == "__main__":
    main()
