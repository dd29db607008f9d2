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
SIGINT (escalating to SIGTERM/SIGKILL) and is reaped. A node that dies during the run ends it the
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

from lc_monitor.app.commands._common import add_scenario_arguments, fmt, print_json

NAME = "run"
HELP = "run plant, PID and monitor as ROS 2 nodes over DDS and compare with the in-process loop"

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
                self.found, self.line = True, line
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
        self.level = 0
        self.message = ""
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
            if joint != self.primary:
                continue
            self.values, self.level, self.message = values, level, st.message
            self.count += 1
            now = time.monotonic()
            if self.first_wall is None and self.samples > 0:
                self.first_wall, self.first_samples = now, self.samples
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
    group = ProcessGroup(lease.domain_id, log_dir=run_dir,
                         env={"ROS_LOG_DIR": str(run_dir / "ros")})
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
        drain_until: float | None = None
        drained_at = -1  # the monitor's sample count when the drain (re)started
        budget = START_TIMEOUT + (duration * 1.5 if args.realtime else duration * 2.0)
        deadline = time.monotonic() + budget
        last_progress = 0.0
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
            if tty and time.monotonic() - last_progress > 0.25:
                last_progress = time.monotonic()
                t = watcher.samples * scenario.control_period if args.realtime \
                    else (stamp or 0) * 1e-9
                cyc = "CYCLE" if watcher.values.get("detected") == "true" else "no cycle"
                rate = watcher.rate()
                rtxt = f"{rate:7.0f} steps/s" if math.isfinite(rate) else "starting"
                sys.stderr.write(f"\r  lcsim run: t = {t:8.2f} / {duration:.2f} s  {cyc:<9}"
                                 f" {rtxt:<16}")
                sys.stderr.flush()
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
        if tty:
            sys.stderr.write("\n")
    except (KeyboardInterrupt, _Stop):
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
        codes = group.stop(grace=5.0)
        raw = dict(watcher.values) if watcher is not None else {}
        by_joint = dict(watcher.by_joint) if watcher is not None else {}
        levels = dict(watcher.levels) if watcher is not None else {}
        messages = dict(watcher.messages) if watcher is not None else {}
        rate = watcher.rate() if watcher is not None else math.nan
        if plant_end is not None and plant_end.poll():
            # lock-step: the plant's own count between t = 0 and end_time (the monitor's statuses
            # only sample it, and see nothing when it watches a joint the plant lacks)
            found = re.search(r"\(([\d.]+) steps/s\)", plant_end.line)
            rate = float(found.group(1)) if found else rate
        message = watcher.message if watcher is not None else ""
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
    if not args.no_reference:
        from lc_monitor.measure import measure_limit_cycle
        from lc_monitor.simulate import simulate

        for joint, loop in sf.joints.items():  # the joints are independent loops
            ref = simulate(loop, duration)
            references[joint] = measure_limit_cycle(ref.t, ref.x).to_dict()
            references[joint]["samples"] = len(ref.t)
            references[joint]["final_x"] = float(ref.x[-1])
    reference = references.get(next(iter(sf.joints))) if references else None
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
    if args.json:
        print_json(out)
        return 0
    if sf.multi_joint:
        _print_joints(out, references, scenario.units)
        return 0
    _print_summary(out, online, reference, scenario.units)
    return 0


def _print_joints(out: dict[str, Any], references: dict[str, dict[str, Any]],
                  units: Any) -> None:
    """The summary of a multi-joint run: one row per joint, monitor beside reference."""
    w = sys.stdout.write
    w(f"lcsim run {out['scenario']}: {len(out['joints'])} joints, {out['duration']:.2f} s sim "
      f"({out['mode']}) in {out['wall_time']:.1f} s wall, "
      f"~{fmt(out['steps_per_second'], digits=4)} steps/s, ROS_DOMAIN_ID {out['domain_id']}\n")
    pos = f" [{units.position}]" if units.position else ""
    rows = [("joint", "monitor", "cycle (monitor)", "cycle (reference)", f"amplitude{pos}",
             "period [s]", f"final position{pos}")]
    yes_no = {True: "yes", False: "no", None: "-"}
    for joint in out["joints"]:
        on = out["online_by_joint"].get(joint, {})
        ref = references.get(joint, {})
        rows.append((joint, out["online_levels"].get(joint, "-"),
                     yes_no[on.get("detected")] if on else "not watched",
                     yes_no[ref.get("detected")] if ref else "-",
                     f"{fmt(on.get('measured_amplitude'))} / {fmt(ref.get('amplitude'))}",
                     f"{fmt(on.get('measured_period'))} / {fmt(ref.get('period'))}",
                     fmt(ref.get("final_x"))))
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        w("  " + "  ".join(str(c).ljust(widths[i]) for i, c in enumerate(r)).rstrip() + "\n")
    w("  (amplitude and period: monitor / in-process reference)\n")
    for joint in out["joints"]:
        if joint in out["online_messages"]:
            w(f"  {joint}: {out['online_messages'][joint]}\n")
    if out["record"]:
        w(f"  recorded to {out['record']}\n")
    w(f"  logs: {out['log_dir']}\n")


def _print_summary(out: dict[str, Any], online: dict[str, Any],
                   reference: dict[str, Any] | None, units: Any) -> None:
    w = sys.stdout.write
    w(f"lcsim run {out['scenario']}: {out['duration']:.2f} s sim ({out['mode']}) in "
      f"{out['wall_time']:.1f} s wall, ~{fmt(out['steps_per_second'], digits=4)} steps/s, "
      f"{out['samples']} samples, ROS_DOMAIN_ID {out['domain_id']}\n")
    w(f"  monitor: {out['online'].get('message', '')}\n")
    method = online.get("predicted_method") or ""
    rows = [("", "online (monitor)", f"predicted ({method or 'monitor'})",
             "in-process reference")]
    ref = reference or {}
    yes_no = {True: "true", False: "false", None: "?"}
    rows.append(("cycle", yes_no[online.get("detected")],
                 str(online.get("predicted_state", "?")),
                 str(ref.get("detected", "-")).lower() if reference else "-"))
    pos = f" [{units.position}]" if units.position else ""
    rows.append((f"amplitude{pos}", fmt(online.get("measured_amplitude")),
                 fmt(online.get("predicted_amplitude")), fmt(ref.get("amplitude"))))
    rows.append(("period [s]", fmt(online.get("measured_period")),
                 fmt(online.get("predicted_period")), fmt(ref.get("period"))))
    rows.append(("omega [rad/s]", fmt(online.get("measured_omega")),
                 fmt(online.get("predicted_omega")), fmt(ref.get("omega"))))
    rows.append(("stability / method", "", f"{online.get('predicted_stability') or ''} "
                 f"{method}".strip(), ""))
    widths = [max(len(str(r[i])) for r in rows) for i in range(4)]
    for r in rows:
        w("  " + "  ".join(str(c).ljust(widths[i]) for i, c in enumerate(r)).rstrip() + "\n")
    state = online.get("predicted_state")
    if state == "pending":
        w("  prediction: still computing when the run ended (the first DF table of a friction "
          "model can take minutes); `lcsim predict` gives it offline\n")
    elif state in ("none", "error", "no_model"):
        w(f"  prediction: {state}: {online.get('predicted_reason', '')}\n")
    else:
        if online.get("predicted_reason"):
            w(f"  prediction by {method}: {online['predicted_reason']}\n")
        meas, pa = online.get("measured_amplitude"), online.get("predicted_amplitude")
        mp, pp = online.get("measured_period"), online.get("predicted_period")
        if None not in (meas, pa, mp, pp) and meas > 0 and mp > 0:
            w(f"  {method} vs measured: amplitude {pa / meas - 1:+.2%}, period "
              f"{pp / mp - 1:+.2%}\n")
    if state == "ok":
        _print_other_methods(w, online, units.suffix("position"))
    if reference and not reference.get("detected") and reference.get("reason"):
        w(f"  reference: {reference['reason']}\n")
    if out["record"]:
        w(f"  recorded to {out['record']}\n")
    w(f"  logs: {out['log_dir']}\n")


def _print_other_methods(w: Any, online: dict[str, Any], u: str) -> None:
    """The stick-slip map and DF lines beside a headline (a ``none`` reason has them already)."""
    ssa = online.get("predicted_stick_slip_amplitude")
    if ssa is not None:
        err = online.get("predicted_stick_slip_amplitude_error_vs_orbit")
        perr = online.get("predicted_stick_slip_period_error_vs_orbit")
        vs = ("" if err is None or perr is None
              else f", error vs orbit: amplitude {err:+.1%}, period {perr:+.1%}")
        w(f"  stick-slip map (fast estimate): amplitude {fmt(ssa)}{u}, period "
          f"{fmt(online.get('predicted_stick_slip_period'))} s{vs}\n")
    elif online.get("predicted_stick_slip_reason"):
        w(f"  stick-slip map: none: {online['predicted_stick_slip_reason']}\n")
    df_state = online.get("predicted_df_state")
    if df_state == "roots":
        w(f"  describing function ({online.get('predicted_df_method')}): "
          f"{online.get('predicted_df_count')} root(s), best amplitude "
          f"{fmt(online.get('predicted_df_amplitude'))}{u}, period "
          f"{fmt(online.get('predicted_df_period'))} s\n")
    elif df_state == "none":
        w(f"  describing function: no intersection: {online.get('predicted_df_reason', '')}\n")
