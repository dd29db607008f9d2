"""``lcsim analyze BAG``: offline measurement and prediction from a recorded bag, every joint.

One row per joint of the JointState topic (and per joint the monitor published statuses of that
the topic never carried), then, when one joint is analysed, its full offline status and the
comparison with the online monitor.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from lc_monitor.app.commands._common import CYCLE_MARGIN, fmt, print_json

NAME = "analyze"
HELP = ("analyse a recorded rosbag2 MCAP bag offline (same measurement and prediction as the "
        "online monitor; compared with what it published)")
EPILOG = """exit status:
  0  analysed; offline == online for every joint where the bag holds the monitor's statuses
     (or none to compare: a foreign bag), no gap in any joint's sample stamps, no message
     dropped by the recorder. Levels ERROR/STALE depend on when messages reached the monitor:
     counted, their key/values compared, the level itself not
  1  analysed, but offline differs from online for a joint, or samples are missing: gaps in
     the sample stamps (an interval > 1.5 x the median) or drops the recorder counted
     (metadata.yaml lcsim_recording, real-time runs)
  2  bad input: missing/unreadable/damaged bag (any checksum or index that does not match,
     truncated without --recover), bad metadata.yaml, no usable JointState topic or joint,
     bad options (e.g. --report pointing at a file)"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim analyze``."""
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("bag", metavar="BAG", help="bag folder (with metadata.yaml) or .mcap file")
    parser.add_argument("--topic", default=None, metavar="T",
                        help="sensor_msgs/msg/JointState topic (default: the only one, else "
                             "the only one named joint_states, in any namespace)")
    parser.add_argument("--joint", default=None, metavar="NAME",
                        help="analyse this joint only (default: every joint; the details are "
                             "the scenario's monitor.joint_name, else the first joint)")
    parser.add_argument("--scenario", default=None, metavar="NAME|FILE",
                        help="loop model to predict with when the bag stores none (or to "
                             "replace the stored one)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="SECTION.KEY=VALUE", help="override a --scenario value")
    parser.add_argument("--reference", default=None, metavar="T",
                        help="replay this recorded reference topic (sensor_msgs/msg/JointState "
                             "by joint name, or std_msgs/msg/Float64 of the monitor's "
                             "reference_joint, else the analysed joint) when the bag has no log "
                             "of the monitor's applied references (default: the monitor's "
                             "reference_topic, if recorded)")
    parser.add_argument("--recover", action="store_true",
                        help="read a truncated recording (killed recorder) up to its last "
                             "complete chunk")
    parser.add_argument("--no-predict", dest="predict", action="store_false",
                        help="measurement only, even when a loop model is known")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="write an HTML report (index.html + PNGs) into DIR")


def _load_model(name: str, overrides: list[str]) -> Any:
    """A single-joint Scenario, or ``{joint: Scenario}`` of a multi-joint file."""
    from lc_monitor.scenario import (
        apply_overrides,
        joint_names,
        load_joint_scenarios,
        load_scenario,
        read_sections,
        resolve_scenario_path,
    )

    sections = apply_overrides(read_sections(resolve_scenario_path(name)), overrides)
    if joint_names(sections):
        return load_joint_scenarios(name, overrides)
    return load_scenario(name, overrides)


def _verdict(status: Any) -> str:
    """``WARN 0.0681 m, 17.59 s`` / ``OK``: the offline core's level and cycle."""
    from lc_monitor.units import Units

    if status is None:
        return "-"
    m = status.measured
    if status.level != "WARN":
        return status.level
    units = Units.unknown() if status.joint_type is None else Units.of(status.joint_type)
    amp, per = m.amplitude, m.period
    return f"WARN {fmt(amp, digits=4)}{units.suffix('position')}, {fmt(per, 's', digits=4)}"


def _short(text: str, width: int = 48) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def _table(analysis: Any) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = [("joint", "samples", "duration", "offline", "online (last)",
                                    "compared", "offline == online")]
    for joint, r in analysis.joints.items():
        d = r.to_dict()
        online = "-"
        if r.online is not None:
            online = _short(f"{_LEVELS.get(r.online['level'], r.online['level'])} "
                            f"{r.online['message']}")
        equal = {None: "-", True: "yes", False: f"NO ({len(r.mismatches)})"}[r.equal]
        gaps = f", {r.gaps} gaps" if r.gaps else ""
        rows.append((joint, str(r.samples), fmt(d["duration"], "s", digits=4),
                     _verdict(r.status_object), online, str(r.compared), equal + gaps))
    for joint in analysis.without_samples:
        rows.append((joint, "0", "-", "no usable sample", "-", "-", "-"))
    for joint, sts in analysis.online_only.items():
        last = sts[-1]
        rows.append((joint, "-", "-", f"not in {analysis.topic}",
                     _short(f"{last.level_name} {last.message}"), "-", "-"))
    return rows


_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def _model_check(analysis: Any) -> dict[str, dict[str, Any]]:
    """Per joint with a measured cycle and a predicted one: their relative differences and
    whether they agree within :data:`CYCLE_MARGIN` (a given model against the recording)."""
    out: dict[str, dict[str, Any]] = {}
    for joint, r in analysis.joints.items():
        st = r.status_object
        if st is None or not st.measured.detected or st.predicted.state != "ok":
            continue
        amp = st.predicted.amplitude / st.measured.amplitude - 1.0
        per = st.predicted.period / st.measured.period - 1.0
        out[joint] = {"method": st.predicted.method, "amplitude_rel_error": amp,
                      "period_rel_error": per, "margin": CYCLE_MARGIN,
                      "agrees": max(abs(amp), abs(per)) <= CYCLE_MARGIN}
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim analyze``; the exit status is :data:`EPILOG`'s."""
    from pathlib import Path

    from lc_monitor.app.errors import CliError
    from lc_monitor.monitor.offline import analyze_joints, iter_offline_statuses

    if args.report is not None and Path(args.report).exists() and not Path(args.report).is_dir():
        raise CliError(f"--report {args.report} exists and is not a folder")

    scenario = None
    if args.scenario is not None:
        scenario = _load_model(args.scenario, args.overrides)
    elif args.overrides:
        raise ValueError("--set needs --scenario")
    analysis = analyze_joints(args.bag, topic=args.topic,
                              joints=None if args.joint is None else [args.joint],
                              scenario=scenario, recover=args.recover, predict=args.predict,
                              reference_topic=args.reference)
    result = analysis.result
    report = None
    if args.report:
        from lc_monitor.app.bag_report import write_report

        try:
            report = write_report(analysis, args.report)
        except OSError as err:
            raise CliError(f"cannot write the report into {args.report}: "
                           f"{err.strerror or err}") from None
    checks = _model_check(analysis) if args.scenario is not None else {}
    if args.json:
        d = analysis.to_dict()
        d["report"] = None if report is None else str(report)
        if args.scenario is not None:
            d["model_check"] = checks
        print_json(d)
    else:
        w = sys.stdout.write
        w(f"bag: {result.bag}{'  (truncated, recovered)' if result.truncated else ''}\n")
        w(f"topic: {result.topic}  joints: {len(analysis.joints)}  "
          f"scenario: {result.scenario_name or '-'}"
          f"{f' (from {result.scenario_source})' if result.scenario_source else ''}  "
          f"parameter changes: {result.parameter_changes}  core: {result.core}\n")
        rows = _table(analysis)
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        for r in rows:
            w("  " + "  ".join(c.ljust(widths[i]) for i, c in enumerate(r)).rstrip() + "\n")
        if analysis.not_followed:
            w(f"joints: {analysis.not_followed} more joints not followed (over the limit)\n")
        single = len(analysis.joints) == 1
        if single:
            dur = result.to_dict()["duration"]
            w(f"joint: {result.joint}  samples: {result.samples}  duration: {fmt(dur, 's')}\n")
            w("offline:\n")
            for line in iter_offline_statuses(result):
                w(line + "\n")
        if not any(r.online_statuses for r in analysis.joints.values()):
            w("online monitor: no statuses of these joints in the bag, none compared\n")
        for joint, r in analysis.joints.items():
            who = "online monitor" if single else f"online monitor, {joint}"
            if r.equal is None:
                if r.online_statuses:
                    w(f"{who}: {r.online_statuses} statuses in the bag, none compared\n")
            elif r.equal:
                unmodelled = (f", no model offline in {r.offline_without_model}"
                              if r.offline_without_model else "")
                w(f"{who}: offline == online ({r.compared} statuses compared; online "
                  f"prediction pending in {r.pending_predictions}, stale in "
                  f"{r.stale_predictions}{unmodelled}; level not compared in "
                  f"{r.levels_not_compared} (ERROR/STALE: receipt time))\n")
            else:
                w(f"{who}: {len(r.mismatches)} differences in {r.compared} statuses "
                  "compared:\n")
                for line in r.mismatches[:20]:
                    w(f"  {line}\n")
            if r.model:
                w(f"model, {joint}: {r.model}\n")
            if r.references:
                w(f"references, {joint}: {r.references} from {r.reference}\n")
            if r.gaps:
                w(f"{who}: samples: {r.gaps} gaps in the stamps, the longest "
                  f"{fmt(r.longest_gap_s, 's')}\n")
            if r.unmatched:
                w(f"{who}: {r.unmatched} statuses not compared (more samples than the bag "
                  "holds, or no samples key)\n")
        if result.recording is not None:
            per = result.recording.get("dropped_messages", {})
            lost = ", ".join(f"{k} {v}" for k, v in per.items() if v)
            w(f"recorder: {result.dropped} messages dropped{f' ({lost})' if lost else ''}\n")
            late = {k: v for k, v in result.recording.get("missed_at_start", {}).items()
                    if v and result.recording["dropped_messages"].get(k) is not None}
            if late:
                w("recorder: subscribed after the first messages of "
                  + ", ".join(f"{k} ({v})" for k, v in late.items()) + "\n")
        for note in analysis.notes:
            w(f"note: {note}\n")
        for joint, c in checks.items():
            if not c["agrees"]:
                w(f"warning: joint {joint}: the cycle {args.scenario} predicts ({c['method']}) "
                  f"differs from the measured one: amplitude {c['amplitude_rel_error']:+.1%}, "
                  f"period {c['period_rel_error']:+.1%} (margin {CYCLE_MARGIN:.0%})\n")
        if report is not None:
            w(f"report: {report}\n")
    return 1 if analysis.equal is False or not analysis.complete else 0
