"""``lcsim run``: the three nodes over DDS (plus the recorder), then a summary beside the
in-process reference.

The nodes run as separate OS processes resolved like ``ros2 run`` (ament index prefix +
``lib/<pkg>/<exe>``), each in its own session, on a ``ROS_DOMAIN_ID`` no concurrent run on this
host holds (flock-ed lease; so each run's lock-step plant is the one ``/clock`` publisher of its
domain), configured by one generated ``--params-file``. A multi-joint scenario (``plant.joints``)
runs the same three nodes: one plant and one PID for every joint, the monitor with its section as
it is; the reference is every joint's in-process loop. The run ends when the monitor has consumed
the last sample, or when the plant has logged its ``end_time`` and the monitor then reports no
newer sample for :data:`DRAIN` s; on Ctrl-C or SIGTERM; then every process group gets
SIGINT (escalating to SIGTERM/SIGKILL) and is reaped; should this process be killed without
that, the kernel sends every node SIGTERM, and they keep the domain leased until they are gone
(:class:`~lc_monitor.app.launcher.ProcessGroup`). A node that dies during the run ends it the
same way, with one line naming the node and its log file and exit status :data:`EXIT_NODE_DIED`
(the statuses are in the command's ``--help``).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from lc_monitor.app.commands._common import (
    add_scenario_arguments,
    console,
    fmt,
    print_json,
)

NAME = "run"
HELP = "run plant, PID and monitor as ROS 2 nodes over DDS and compare with the in-process loop"

#: s of wall time between progress lines when stderr is not a terminal (CI logs, ``| tee``)
PROGRESS_EVERY = 5.0
START_TIMEOUT = 60.0  # s of wall time for the nodes to come up and the first sample to flow
#: s of wall time the monitor may go without a new sample after the plant logged end_time before
#: the run ends anyway (a monitor watching a joint the plant does not have never reports one)
DRAIN = 5.0

#: Exit statuses of ``lcsim run``.
EXIT_OK = 0           # the run finished; summary printed
EXIT_BAD_INPUT = 2    # bad scenario, value or file, missing executable, busy domain, timeout
EXIT_NODE_DIED = 3    # a node exited during the run (one line names it and its log file)
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM; every node stopped

EPILOG = f"""\
exit status:
  {EXIT_OK}    the run finished (summary or JSON on stdout)
  {EXIT_BAD_INPUT}    bad input: scenario, value or file, missing executable (`make build`), a busy
       --domain-id, or the run did not finish in time (one line on stderr)
  {EXIT_NODE_DIED}    a node died during the run: one line on stderr names it, its exit code and its
       log file; every other node is stopped and reaped
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C or SIGTERM); every node stopped and reaped
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim run``."""
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    add_scenario_arguments(parser)
    parser.add_argument("--realtime", action="store_true",
                        help="wall-clock plant instead of lock-step (runs for DURATION s of wall)")
    parser.add_argument("--record", metavar="DIR",
                        help="record all topics into the rosbag2 MCAP bag folder DIR")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--domain-id", type=int, default=None, metavar="ID",
                        help="ROS_DOMAIN_ID to use (default: a free one, leased for the run)")
    parser.add_argument("--prediction-wait", type=float, default=5.0, metavar="S",
                        help="after the end, wait up to S s for a prediction still being "
                        "computed (default 5)")
    parser.add_argument("--no-reference", action="store_true",
                        help="skip the in-process reference simulation")
    parser.add_argument("--log-dir", metavar="DIR",
                        help="node logs and the params file (default: log/runs/<scenario>-...)")
    parser.add_argument("--verbose", action="store_true",
                        help="also print each prediction method's details (the describing "
                        "function's closest approach, the orbit's Floquet multiplier)")


class _Stop(Exception):
    """SIGTERM received."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Stop()


def _run_dir(args: argparse.Namespace, scenario: str) -> Path:
    if args.log_dir:
        return Path(args.log_dir)
    root = os.environ.get("LCSIM_ROOT")
    base = Path(root) / "log" / "runs" if root else Path(tempfile.gettempdir()) / "lcsim-runs"
    return base / f"{scenario}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"


class _LogWatch:
    """Whether a process's log (a file that only grows) has shown ``words`` on one line yet."""

    def __init__(self, path: Path | None, *words: str) -> None:
        self._path = path
        self._words = words
        self._seen = 0
        self._tail = ""
        self.found = False
        self.line = ""  # the line that matched
        self.wall: float | None = None  # time.monotonic() when the match was seen

    def poll(self) -> bool:
        if self.found or self._path is None or not self._path.exists():
            return self.found
        with self._path.open("rb") as f:
            f.seek(self._seen)
            new = f.read()
        self._seen += len(new)
        lines = (self._tail + new.decode(errors="replace")).split("\n")
        self._tail = lines.pop()  # an unfinished line waits for its end
        for line in lines:
            if all(w in line for w in self._words):
                self.found, self.line, self.wall = True, line, time.monotonic()
                break
        return self.found


class _Watcher:
    """The CLI's own node: reads the monitor's /diagnostics (no hot topics: no load added).

    It follows every joint's status of the node ``node_name`` (the monitor names each joint's
    status ``<fully qualified node name>: <joint>``); ``values``, ``level`` and ``message`` are
    those of the ``primary`` joint (the run's progress), ``by_joint`` holds each joint's last.
    """

    def __init__(self, domain_id: int, node_name: str, primary: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import Int64

        self._rclpy = rclpy
        self.prefix = f"{node_name}: "
        self.primary = primary
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("lcsim_run", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.values: dict[str, str] = {}
        self.by_joint: dict[str, dict[str, str]] = {}  # the last status of each joint
        self.levels: dict[str, int] = {}
        self.messages: dict[str, str] = {}
        self.data_levels: dict[str, int] = {}
        self.data_messages: dict[str, str] = {}
        self.level = 0
        self.message = ""
        self.data_message = ""  # the last OK/WARN message: what the data said, not staleness
        self.count = 0
        self.first_wall: float | None = None
        self.first_samples = 0
        self.last_wall = 0.0
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        self.recorded_ns = -1  # the recorder's ~/progress
        self.node.create_subscription(Int64, "/recorder/progress", self._on_progress, 10)

    def _on_progress(self, msg: Any) -> None:
        self.recorded_ns = int(msg.data)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if not st.name.startswith(self.prefix):
                continue
            joint = st.name[len(self.prefix):]
            values = {kv.key: kv.value for kv in st.values}
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) \
                else int(st.level)
            self.by_joint[joint], self.levels[joint] = values, level
            self.messages[joint] = st.message
            if level in (0, 1):  # what the data said, not a staleness after the end
                self.data_levels[joint], self.data_messages[joint] = level, st.message
            if joint != self.primary:
                continue
            before = self.samples
            self.values, self.level, self.message = values, level, st.message
            if level in (0, 1):
                self.data_message = st.message
            self.count += 1
            now = time.monotonic()
            if self.first_wall is None and self.samples > 0:
                self.first_wall, self.first_samples = now, self.samples
            if self.samples != before:  # statuses after the last sample are not stepping
                self.last_wall = now

    @property
    def samples(self) -> int:
        try:
            return int(self.values.get("samples", "0"))
        except ValueError:
            return 0

    @property
    def last_stamp_ns(self) -> int | None:
        v = self.values.get("last_stamp_ns", "")
        return int(v) if v else None

    def rate(self) -> float:
        """Samples per wall second seen through the monitor's statuses."""
        if self.first_wall is None or self.last_wall <= self.first_wall:
            return math.nan
        return (self.samples - self.first_samples) / (self.last_wall - self.first_wall)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self._rclpy.try_shutdown(context=self.context)


class _Progress:
    """The run's progress on stderr: a rich progress bar on a terminal, else one plain line every
    :data:`PROGRESS_EVERY` s (no carriage returns: CI logs and ``| tee`` read it line by line).

    ``steps/s`` is the one speed measure of ``lcsim run``: simulated control steps per second of
    wall time since sample 0 (during the run from the monitor's latest sample, at the end the
    plant's own count between t = 0 and end_time).
    """

    def __init__(self, duration: float, tty: bool) -> None:
        self.duration = duration
        self._last = time.monotonic()
        self._bar: Any = None
        self._task: Any = None
        if tty:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn

            self._bar = Progress(TextColumn("  lcsim run"), BarColumn(),
                                 TextColumn("t = {task.completed:8.2f} / {task.total:.2f} s"),
                                 TextColumn("{task.fields[rate]}"),
                                 TextColumn("{task.fields[cycle]}"),
                                 console=Console(stderr=True), transient=False)
            self._task = self._bar.add_task("run", total=duration, rate="starting",
                                            cycle="")
            self._bar.start()

    def update(self, t: float, rate: float, cycle: bool) -> None:
        """The simulated time reached, the speed so far and whether a cycle is detected."""
        rtxt = f"{rate:,.0f} steps/s" if math.isfinite(rate) else "starting"
        ctxt = "limit cycle detected" if cycle else "no limit cycle yet"
        if self._bar is not None:
            self._bar.update(self._task, completed=min(t, self.duration), rate=rtxt, cycle=ctxt)
            return
        now = time.monotonic()
        if now - self._last >= PROGRESS_EVERY:
            self._last = now
            frac = t / self.duration if self.duration > 0 else 1.0
            sys.stderr.write(f"lcsim run: t = {t:.1f} / {self.duration:.1f} s simulated "
                             f"({frac:.0%}), {rtxt}, {ctxt}\n")
            sys.stderr.flush()

    def close(self) -> None:
        """End the bar (idempotent)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def _monitored_joint(scenario: Any) -> str:
    """The joint the run's monitor watches (its ``joint_name``, else the plant's)."""
    for sec in ("monitor", "plant"):
        name = scenario.sections.get(sec, {}).get("ros__parameters", {}).get("joint_name")
        if name:
            return str(name)
    return "joint1"


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim run``."""
    from lc_monitor.app.errors import CliError
    from lc_monitor.app.launch_spec import loop_scenario_file
    from lc_monitor.app.launcher import (
        DomainLease,
        ProcessGroup,
        has_executable,
        node_sections,
        params_file,
        plant_profiles_env,
    )
    from lc_monitor.simulate import n_samples

    sf = loop_scenario_file(args.scenario, args.overrides)
    scenario = sf.first  # the joints share the control period and the duration
    duration = float(args.duration if args.duration is not None else scenario.duration)
    if not math.isfinite(args.prediction_wait) or args.prediction_wait < 0:
        raise ValueError(f"--prediction-wait must be >= 0, got {args.prediction_wait}")
    n = n_samples(duration, scenario.control_period)
    final_ns = (n - 1) * scenario.control_period_ns
    record = args.record is not None
    if record and not has_executable("lc_monitor", "recorder"):
        raise CliError("--record needs the lc_monitor recorder executable (run `make build`)")
    for pkg, exe in (("friction_plant", "plant"), ("lc_pid", "pid"),
                     ("lc_monitor", "monitor")):
        if not has_executable(pkg, exe):
            raise CliError(f"executable {pkg}/{exe} not found in the ament index (`make build`)")

    try:
        lease = DomainLease(args.domain_id)
    except RuntimeError as err:
        raise CliError(str(err)) from None
    run_dir = _run_dir(args, sf.name)
    run_dir.mkdir(parents=True, exist_ok=True)
    extra: dict[str, dict[str, Any]] = {}
    if record:
        extra["recorder"] = {"output": str(Path(args.record).resolve()), "topics": [""],
                             "scenario_yaml": sf.to_yaml(),
                             "use_sim_time": not args.realtime}
    sections = node_sections(sf.sections, duration=duration, realtime=args.realtime,
                             subscribers=3 if record else 2, extra=extra)
    pfile = params_file(sections, run_dir / "params.yaml")
    tty = sys.stderr.isatty()
    # The nodes hold the lease with us: if we are killed, the id stays taken until they are gone.
    group = ProcessGroup(lease.domain_id, log_dir=run_dir,
                         env={"ROS_LOG_DIR": str(run_dir / "ros")}, lease=lease)
    watcher: _Watcher | None = None
    old_term = signal.signal(signal.SIGTERM, _on_sigterm)
    # SIGINT stops the run also when it was started as a shell's background job, which starts
    # with SIGINT ignored (the nodes do the same, see friction_plant.lifecycle)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    interrupted = False
    died: list[Any] = []  # the node processes found dead during the run
    wall0 = time.monotonic()
    codes: dict[str, int | None] = {}
    plant_end: _LogWatch | None = None
    bar: _Progress | None = None
    try:
        primary = next(iter(sf.joints)) if sf.multi_joint else _monitored_joint(scenario)
        watcher = _Watcher(lease.domain_id, "/monitor", primary)
        ros = ["--params-file", str(pfile)]
        if record:
            group.start_node("recorder", "lc_monitor", "recorder", ros)
        group.start_node("monitor", "lc_monitor", "monitor", ros)
        group.start_node("pid", "lc_pid", "pid", ros)
        plant = group.start_node("plant", "friction_plant", "plant", ros,
                                 env=None if args.realtime else plant_profiles_env(run_dir))
        plant_end = _LogWatch(plant.log_path, "end_time", "reached")
        plant_start = _LogWatch(plant.log_path, "subscribers matched", "t = 0")
        bar = _Progress(duration, tty)

        def show_progress() -> None:
            assert bar is not None and watcher is not None and plant_start is not None
            if args.realtime:
                t, rate = watcher.samples * scenario.control_period, watcher.rate()
            else:
                t = (watcher.last_stamp_ns or 0) * 1e-9
                if t > 0 and plant_start.poll() and plant_start.wall is not None:
                    # the plant's end is the end of its steps (not of the drain after it)
                    end = plant_end.wall if plant_end is not None and plant_end.found \
                        else time.monotonic()
                    rate = round(t / scenario.control_period) / max(
                        (end or time.monotonic()) - plant_start.wall, 1e-9)
                else:
                    rate = math.nan
            # a cycle in any joint the monitor watches (one joint: the run's)
            bar.update(t, rate, any(v.get("detected") == "true"
                                    for v in [watcher.values, *watcher.by_joint.values()]))

        drain_until: float | None = None
        drained_at = -1  # the monitor's sample count when the drain (re)started
        budget = START_TIMEOUT + (duration * 1.5 if args.realtime else duration * 2.0)
        deadline = time.monotonic() + budget
        while True:
            watcher.spin(0.1)
            died = [p for p in group if not p.alive()]
            if died:
                break  # reported after every other node is stopped (below)
            stamp = watcher.last_stamp_ns
            # lock-step stamps start at 0; real-time ones at the wall clock: count samples there
            if args.realtime:
                if watcher.samples >= n:
                    break
            elif stamp is not None and stamp >= final_ns:
                break
            if plant_end.poll():  # the plant stopped at end_time (either mode)
                progress = watcher.samples
                if drain_until is None or progress != drained_at:  # the monitor still moves on
                    drain_until, drained_at = time.monotonic() + DRAIN, progress
                if time.monotonic() > drain_until:
                    break  # the plant is done; the monitor stopped short of its final sample
            if time.monotonic() > deadline:
                raise CliError(f"run did not finish within {budget:.0f} s wall "
                               f"(monitor at {(stamp or 0) * 1e-9:.2f} s); logs in {run_dir}")
            show_progress()
        if record and not args.realtime:
            # Lock-step: the recorder may be behind (back-pressure bounds it); the plant's
            # samples it has not acknowledged die with the plant, so wait for the final one.
            while watcher.recorded_ns < final_ns:
                if time.monotonic() > deadline:
                    raise CliError(f"the recorder did not catch up within {budget:.0f} s wall "
                                   f"(at {watcher.recorded_ns * 1e-9:.2f} s); logs in {run_dir}")
                watcher.spin(0.1)
        wait_end = time.monotonic() + args.prediction_wait
        # "no_model" too: for a moment at start the monitor has not read the plant and pid yet
        while not died and watcher.values.get("predicted_state") in ("pending", "no_model") \
                and time.monotonic() < wait_end:
            watcher.spin(0.1)
        show_progress()  # the last sample's
        bar.close()
    except (KeyboardInterrupt, _Stop):
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
        codes = group.stop(grace=5.0)
        raw = dict(watcher.values) if watcher is not None else {}
        by_joint = dict(watcher.by_joint) if watcher is not None else {}
        levels = dict(watcher.levels) if watcher is not None else {}
        messages = dict(watcher.messages) if watcher is not None else {}
        data_levels = dict(watcher.data_levels) if watcher is not None else {}
        data_messages = dict(watcher.data_messages) if watcher is not None else {}
        rate = watcher.rate() if watcher is not None else math.nan
        if plant_end is not None and plant_end.poll():
            # lock-step: the plant's own count between t = 0 and end_time (the monitor's statuses
            # only sample it, and see nothing when it watches a joint the plant lacks)
            found = re.search(r"\(([\d.]+) steps/s\)", plant_end.line)
            rate = float(found.group(1)) if found else rate
        message = (watcher.data_message or watcher.message) if watcher is not None else ""
        if watcher is not None:
            watcher.close()
        lease.release()
    wall = time.monotonic() - wall0
    if interrupted:
        print(f"lcsim run: interrupted; all nodes stopped (logs in {run_dir})", file=sys.stderr)
        return EXIT_INTERRUPTED
    if died:
        what = "; ".join(f"{p.name} (exit code {codes.get(p.name)}, log {p.log_path})"
                         for p in died)
        print(f"lcsim run: error: node {what} died during the run; the other nodes were stopped",
              file=sys.stderr)
        return EXIT_NODE_DIED

    from lc_monitor.monitor.core import parse_key_values

    online = parse_key_values(raw)  # the monitor's key/values, typed as in `lcsim simulate`
    references: dict[str, dict[str, Any]] = {}
    ref_views: dict[str, dict[str, Any]] = {}  # the reference as the monitor sees it
    if not args.no_reference:
        from lc_monitor.measure import measure_limit_cycle
        from lc_monitor.simulate import simulate

        monitor_params = sf.sections.get("monitor", {}).get("ros__parameters", {})
        for joint, loop in sf.joints.items():  # the joints are independent loops
            ref = simulate(loop, duration)
            references[joint] = measure_limit_cycle(ref.t, ref.x).to_dict()
            references[joint]["samples"] = len(ref.t)
            references[joint]["final_x"] = float(ref.x[-1])
            ref_views[joint] = _monitor_view(ref, monitor_params)
    reference = references.get(next(iter(sf.joints))) if references else None
    ref_view = ref_views.get(next(iter(sf.joints))) if ref_views else None
    predicted, prediction_source = online, "monitor"
    if (not sf.multi_joint and not args.no_reference
            and online.get("predicted_state") in (None, "pending", "no_model")):
        # the monitor's worker had not finished (a loaded machine, a first DF table): the same
        # computation here, so the table and the accuracy sentences still have a prediction
        predicted, prediction_source = _in_process_prediction(scenario), "in-process"
    out = {
        "scenario": sf.name,
        "duration": duration,
        "mode": "realtime" if args.realtime else "lockstep",
        "domain_id": lease.domain_id,
        "wall_time": wall,
        "steps_per_second": rate,
        "samples": int(online.get("samples", 0)),
        "online": {"message": message, **online},
        "reference": reference,
        "prediction_source": prediction_source,
        "prediction": {k: v for k, v in predicted.items() if k.startswith("predicted_")},
        "matches_reference": (None if ref_view is None or args.realtime
                              else _matches(online, ref_view)[0]),
        "record": str(Path(args.record).resolve()) if record else None,
        "log_dir": str(run_dir),
        "exit_codes": codes,
    }
    if sf.multi_joint:
        # one loop per joint: the reference and the monitor's last status of each (the monitor
        # may watch one joint or every one)
        out["joints"] = list(sf.joints)
        out["reference"] = references or None
        out["online_by_joint"] = {j: parse_key_values(v) for j, v in by_joint.items()}
        out["online_levels"] = {j: _LEVELS.get(v, str(v)) for j, v in levels.items()}
        out["online_messages"] = messages
        out["matches_reference"] = {
            j: None if j not in ref_views or j not in out["online_by_joint"] or args.realtime
            else _matches(out["online_by_joint"][j], ref_views[j])[0] for j in sf.joints}
    if args.json:
        print_json(out)
        return 0
    if sf.multi_joint:
        _print_joints(out, references, ref_views, scenario.units, realtime=args.realtime,
                      levels={j: _LEVELS.get(v, str(v)) for j, v in data_levels.items()},
                      messages=data_messages)
        return 0
    _print_summary(out, online, reference, ref_view, scenario, verbose=args.verbose)
    return 0


def _in_process_prediction(scenario: Any) -> dict[str, Any]:
    """The monitor's prediction of the loop, computed here (:func:`predict_sections`, as the
    monitor's worker does), as its typed ``predicted_*`` key/values."""
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.monitor.core import (
        MonitorStatus,
        parse_key_values,
        predict_sections,
        status_key_values,
    )

    sections = {sec: dict(body.get("ros__parameters", {}))
                for sec, body in scenario.sections.items() if isinstance(body, dict)}
    pred = predict_sections(sections, scenario.name)
    none = measure_limit_cycle([0.0], [0.0])  # the status needs a measurement; not used
    status = MonitorStatus(level="OK", message="", samples=0, last_stamp_ns=None,
                           detected=False, measured=none, predicted=pred)
    kv = parse_key_values(status_key_values(status))
    return {k: v for k, v in kv.items() if k.startswith("predicted_")}


def _monitor_view(ref: Any, monitor_params: dict[str, Any]) -> dict[str, Any]:
    """The in-process run as the monitor sees it: its samples through a
    :class:`~lc_monitor.monitor.core.MonitorCore` with the monitor node's detector and
    classifier settings (the scenario's ``monitor`` section over the node's defaults), as typed
    key/values, so the comparison with the monitor is like for like (its early "sustained"
    detection included)."""
    from lc_monitor.hunting import hunting_settings
    from lc_monitor.monitor.core import (
        NODE_DETECTOR_DEFAULTS,
        NODE_HUNTING_DEFAULTS,
        MonitorCore,
        detector_config,
        parse_key_values,
        status_key_values,
    )
    from lc_monitor.params import flatten_params

    flat = flatten_params(monitor_params)
    det = {**NODE_DETECTOR_DEFAULTS,
           **detector_config({k: v for k, v in flat.items() if k.startswith("detector.")})}
    hunt = {**NODE_HUNTING_DEFAULTS,
            **hunting_settings({k: v for k, v in flat.items() if k.startswith("hunting.")})}
    core = MonitorCore(detector=det, hunting=hunt, auto_predict=False, name="reference")
    for k in range(len(ref.t)):
        core.on_sample(int(ref.stamp_ns[k]), float(ref.x[k]), float(ref.v[k]))
    return parse_key_values(status_key_values(core.status()))


def _matches(online: dict[str, Any], reference: dict[str, Any]) -> tuple[bool, list[str]]:
    """Whether the monitor measured what the in-process loop gives (a lock-step run reproduces
    it sample for sample), both as the monitor's typed key/values (:func:`_monitor_view`):
    samples, cycle verdict, amplitude and period, numbers to the tolerance ``lcsim analyze``
    compares the monitor's published numbers with (:data:`lc_monitor.monitor.offline.TEXT_RTOL`).
    Returns the verdict and what differs."""
    from lc_monitor.monitor.offline import TEXT_RTOL

    diffs: list[str] = []
    for key in ("samples", "detected", "measured_amplitude", "measured_period"):
        a, b = online.get(key), reference.get(key)
        if isinstance(a, float) and isinstance(b, float):
            same = (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=TEXT_RTOL)
        else:
            same = a == b
        if not same:
            diffs.append(f"{key.replace('measured_', '')} {fmt(a)} online vs {fmt(b)}")
    return not diffs, diffs


def _rel(a: Any, b: Any) -> float | None:
    """``a / b - 1`` when both are finite numbers and ``b`` is not 0."""
    if not isinstance(a, int | float) or not isinstance(b, int | float) or not b:
        return None
    r = a / b - 1
    return r if math.isfinite(r) else None


def _print_joints(out: dict[str, Any], references: dict[str, dict[str, Any]],
                  views: dict[str, dict[str, Any]], units: Any, *, realtime: bool,
                  levels: dict[str, str], messages: dict[str, str]) -> None:
    """The summary of a multi-joint run: one row per joint, monitor beside reference; the
    monitor's level and message are its last OK/WARN ones (not the staleness after the end)."""
    from rich import box
    from rich.table import Table

    # a log or a pipe gets plain text; a terminal gets the table's box drawing and colour
    con = console(pipe_width=100, markup=False, soft_wrap=True)
    con.print(f"lcsim run {out['scenario']}: {len(out['joints'])} joints, "
              f"{out['duration']:.6g} s simulated ({out['mode']}) in {out['wall_time']:.1f} s "
              f"wall, {fmt(out['steps_per_second'], digits=4)} steps/s (simulated control steps "
              f"per wall second), ROS_DOMAIN_ID {out['domain_id']}")
    pos = f" [{units.position}]" if units.position else ""
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False)
    for head in ("joint", "monitor", "cycle", f"amplitude{pos}", "period [s]",
                 f"final x{pos}", "same"):
        table.add_column(head, justify="left", overflow="fold")
    yes_no = {True: "yes", False: "no", None: "—"}
    for joint in out["joints"]:
        on = out["online_by_joint"].get(joint, {})
        ref, view = references.get(joint, {}), views.get(joint, {})
        table.add_row(joint, levels.get(joint, out["online_levels"].get(joint, "—")),
                      f"{yes_no[on.get('detected')] if on else 'not watched'} / "
                      f"{yes_no[view.get('detected')] if view else '—'}",
                      f"{_dash(on.get('measured_amplitude'))} / "
                      f"{_dash(view.get('measured_amplitude'))}",
                      f"{_dash(on.get('measured_period'))} / {_dash(view.get('measured_period'))}",
                      _dash(ref.get("final_x")),
                      yes_no[out["matches_reference"].get(joint)])
    con.print(table)
    con.print("(cycle, amplitude, period: measured online / in-process reference; final x: the "
              "reference's; same: online matches the reference)")
    verdicts = [v for v in out["matches_reference"].values() if v is not None]
    if verdicts:
        con.print(f"online matches the in-process reference: "
                  f"{'yes' if all(verdicts) else 'no'} ({sum(verdicts)} of {len(verdicts)} "
                  "watched joints)")
    elif realtime:
        con.print("online vs the in-process reference: not compared (--realtime runs on the "
                  "wall clock, not sample for sample)")
    for joint in out["joints"]:
        text = messages.get(joint) or out["online_messages"].get(joint)
        if text:
            con.print(f"  {joint}: {text}")
    if out["record"]:
        con.print(f"recorded to {out['record']}")
    con.print(f"logs: {out['log_dir']}")


def _dash(value: Any, unit: str = "") -> str:
    """A number for the summary tables, "—" when there is none."""
    text = fmt(value, unit)
    return "—" if text == "-" else text


_METHOD_NAMES = {"exact-orbit": "exact orbit", "stick-slip-map": "stick-slip map",
                 "df-numerical": "describing function", "df-analytic": "describing function"}


def _print_summary(out: dict[str, Any], online: dict[str, Any],
                   reference: dict[str, Any] | None, view: dict[str, Any] | None,
                   scenario: Any, *, verbose: bool = False) -> None:
    """The summary of a one-joint run: a table (measured online, predicted, in-process
    reference), the verdict, one sentence per prediction method on its accuracy here."""
    from rich import box
    from rich.table import Table

    units = scenario.units
    # a log or a pipe gets plain text; a terminal gets the table's box drawing and colour
    con = console(pipe_width=100, markup=False, soft_wrap=True)
    con.print(f"lcsim run {out['scenario']}: {out['duration']:.6g} s simulated "
              f"({out['mode']}) in {out['wall_time']:.1f} s wall, "
              f"{fmt(out['steps_per_second'], digits=4)} steps/s (simulated control steps per "
              f"wall second), {out['samples']} samples, ROS_DOMAIN_ID {out['domain_id']}")
    pred = out["prediction"]
    state = pred.get("predicted_state")
    method = pred.get("predicted_method") or ""
    ref = view or {}
    pos = units.position
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False)
    table.add_column("")
    table.add_column("measured online\n(monitor)", justify="right")
    table.add_column(f"predicted\n({_METHOD_NAMES.get(method, method or '—')})",
                     justify="right")
    table.add_column("in-process reference\n(lcsim simulate)", justify="right")
    yes_no = {True: "yes", False: "no", None: "—"}
    pred_cycle = {"ok": "yes", "none": "no", "pending": "still computing",
                  "no_model": "no model", "error": "error"}.get(str(state), "—")
    if state == "ok" and pred.get("predicted_stability"):
        pred_cycle += f", {pred['predicted_stability']}"
    table.add_row("limit cycle", yes_no[online.get("detected")], pred_cycle,
                  yes_no[ref.get("detected")] if view else "—")
    table.add_row(f"amplitude, half peak-to-peak [{pos or '-'}]",
                  _dash(online.get("measured_amplitude")), _dash(pred.get("predicted_amplitude")),
                  _dash(ref.get("measured_amplitude")))
    table.add_row("period [s]", _dash(online.get("measured_period")),
                  _dash(pred.get("predicted_period")), _dash(ref.get("measured_period")))
    table.add_row("ω [rad/s]", _dash(online.get("measured_omega")),
                  _dash(pred.get("predicted_omega")), _dash(ref.get("measured_omega")))
    con.print(table)
    if out["prediction_source"] == "in-process":
        con.print("(the prediction was computed here, as the monitor does: the monitor's was "
                  "still computing when the run ended)")
    match = out.get("matches_reference")
    if match is not None and view is not None:
        _, diffs = _matches(online, view)
        con.print(f"online matches the in-process reference: {'yes' if match else 'no'}"
                  + (" (same samples, cycle, amplitude and period)" if match
                     else f" ({'; '.join(diffs)})"))
    elif out["mode"] == "realtime":
        con.print("online vs the in-process reference: not compared (--realtime runs on the "
                  "wall clock, not sample for sample)")
    if out["online"].get("message"):
        con.print(f"monitor: {out['online']['message']}")
    for line in _accuracy(pred, online, reference or {}, scenario, verbose=verbose):
        con.print(line)
    if view is not None and not view.get("detected") and reference and reference.get("reason"):
        con.print(f"reference: {reference['reason']}")
    if out["record"]:
        con.print(f"recorded to {out['record']}")
    con.print(f"logs: {out['log_dir']}")


def _accuracy(pred: dict[str, Any], online: dict[str, Any], ref: dict[str, Any],
              scenario: Any, *, verbose: bool) -> list[str]:
    """One plain sentence per prediction method: what it is and how far off it is on this loop,
    from this run's numbers (the orbit against the measured cycle, the stick-slip map and the
    describing function against the orbit); ``verbose`` adds each method's own details."""
    state = pred.get("predicted_state")
    lines: list[str] = []
    if state == "pending":
        return ["prediction: still computing when the run ended; `lcsim predict` gives it"]
    if state in ("none", "error", "no_model"):
        lines.append(f"prediction: {state}: {pred.get('predicted_reason', '')}")
    u = scenario.units.suffix("position")
    meas_a = online.get("measured_amplitude") if online.get("detected") else None
    meas_t = online.get("measured_period") if online.get("detected") else None
    orbit = pred.get("predicted_method") == "exact-orbit"
    pa, pt = pred.get("predicted_amplitude"), pred.get("predicted_period")
    lines.append("how good each prediction is, on this loop:")
    if orbit:
        da, dt = _rel(pa, meas_a), _rel(pt, meas_t)
        diff = (f"it is {da:+.1%} in amplitude and {dt:+.1%} in period off the measured cycle"
                if da is not None and dt is not None else "there is no measured cycle to hold "
                "it against")
        lines.append(f"  exact orbit: the periodic solution of the continuous-time loop, with "
                     f"no approximation of the friction or of the waveform; {diff} (the run "
                     f"samples the controller every {scenario.control_period * 1e3:g} ms).")
        if verbose and pred.get("predicted_reason"):
            lines.append(f"    ({pred['predicted_reason']})")
    elif state == "ok":
        lines.append(f"  {pred.get('predicted_method')}: the headline, as the exact orbit was not "
                     f"found ({pred.get('predicted_orbit_reason') or 'no reason given'}).")
    ssa = pred.get("predicted_stick_slip_amplitude")
    if ssa is not None:
        ea = pred.get("predicted_stick_slip_amplitude_error_vs_orbit")
        et = pred.get("predicted_stick_slip_period_error_vs_orbit")
        vs = (f"here it is {ea:+.1%} in amplitude and {et:+.1%} in period off the exact orbit"
              if ea is not None and et is not None else "the orbit was not found to hold it "
              "against")
        lines.append(f"  stick-slip map: a fast estimate (static friction, exact slip phases, "
                     f"A = {fmt(ssa)}{u}, T = {fmt(pred.get('predicted_stick_slip_period'))} s); "
                     f"{vs}.")
    elif pred.get("predicted_stick_slip_reason"):
        lines.append(f"  stick-slip map: no estimate ({pred['predicted_stick_slip_reason']}).")
    df = pred.get("predicted_df_state")
    hr = ref.get("harmonic_ratio") if ref else None
    shape = (f" (the measured motion's harmonics are {hr:.0%} of its fundamental)"
             if isinstance(hr, float) and math.isfinite(hr) else "")
    if df == "roots":
        da = _rel(pred.get("predicted_df_amplitude"), pa) if orbit else None
        dt = _rel(pred.get("predicted_df_period"), pt) if orbit else None
        vs = (f"here it is {da:+.1%} in amplitude and {dt:+.1%} in period off the exact orbit"
              if da is not None and dt is not None else "no exact orbit to hold it against")
        lines.append(f"  describing function: the classic approximation, which assumes the "
                     f"motion is a sine{shape}; A = {fmt(pred.get('predicted_df_amplitude'))}{u}, "
                     f"T = {fmt(pred.get('predicted_df_period'))} s; {vs}.")
    elif df == "none":
        far = ", and a stick-slip cycle is far from one" \
            if online.get("hunting_verdict") == "hunting" else ""
        lines.append(f"  describing function: finds no cycle on this loop: it assumes the motion "
                     f"is a sine{shape}{far}" + (" (details: --verbose)." if not verbose else "."))
    if verbose and pred.get("predicted_df_reason"):
        lines.append(f"    describing function detail: {pred['predicted_df_reason']}")
    return lines
