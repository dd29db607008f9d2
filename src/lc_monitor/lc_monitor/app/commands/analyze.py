"""``lcsim analyze BAG``: offline measurement and prediction from a recorded bag."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import fmt, print_json

NAME = "analyze"
HELP = ("analyse a recorded rosbag2 MCAP bag offline (same measurement and prediction as the "
        "online monitor; compared with what it published)")
EPILOG = """exit status:
  0  analysed; offline == online where the bag holds the monitor's statuses (or none to
     compare: a foreign bag), no gap in the sample stamps, no message dropped by the recorder
  1  analysed, but offline differs from online, or samples are missing: gaps in the sample
     stamps (an interval > 1.5 x the median) or drops the recorder counted (metadata.yaml
     lcsim_recording, real-time runs)
  2  bad input: missing/unreadable/damaged bag (any checksum or index that does not match,
     truncated without --recover), bad metadata.yaml, no usable JointState topic or joint,
     bad options (e.g. --report pointing at a file)"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim analyze``."""
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("bag", metavar="BAG", help="bag folder (with metadata.yaml) or .mcap file")
    parser.add_argument("--topic", default=None, metavar="T",
                        help="sensor_msgs/msg/JointState topic (default: the only one, or "
                             "/joint_states)")
    parser.add_argument("--joint", default=None, metavar="NAME",
                        help="joint name (default: the scenario's monitor.joint_name, else the "
                             "first joint)")
    parser.add_argument("--scenario", default=None, metavar="NAME|FILE",
                        help="loop model to predict with when the bag stores none (or to "
                             "replace the stored one)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="SECTION.KEY=VALUE", help="override a --scenario value")
    parser.add_argument("--recover", action="store_true",
                        help="read a truncated recording (killed recorder) up to its last "
                             "complete chunk")
    parser.add_argument("--no-predict", dest="predict", action="store_false",
                        help="measurement only, even when a loop model is known")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="write an HTML report (index.html + PNGs) into DIR")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim analyze``; the exit status is :data:`EPILOG`'s."""
    from pathlib import Path

    from lc_monitor.app.errors import CliError
    from lc_monitor.monitor.offline import analyze_bag, iter_offline_statuses

    if args.report is not None and Path(args.report).exists() and not Path(args.report).is_dir():
        raise CliError(f"--report {args.report} exists and is not a folder")

    scenario = None
    if args.scenario is not None:
        from lc_monitor.scenario import load_scenario

        scenario = load_scenario(args.scenario, args.overrides)
    elif args.overrides:
        raise ValueError("--set needs --scenario")
    result = analyze_bag(args.bag, topic=args.topic, joint=args.joint, scenario=scenario,
                         recover=args.recover, predict=args.predict)
    report = None
    if args.report:
        from lc_monitor.app.bag_report import write_report

        try:
            report = write_report(result, args.report)
        except OSError as err:
            raise CliError(f"cannot write the report into {args.report}: "
                           f"{err.strerror or err}") from None
    if args.json:
        d = result.to_dict()
        d["report"] = None if report is None else str(report)
        print_json(d)
    else:
        w = sys.stdout.write
        dur = result.to_dict()["duration"]
        w(f"bag: {result.bag}{'  (truncated, recovered)' if result.truncated else ''}\n")
        w(f"topic: {result.topic}  joint: {result.joint}  samples: {result.samples}  "
          f"duration: {fmt(dur, 's')}\n")
        w(f"scenario: {result.scenario_name or '-'}"
          f"{f' (from {result.scenario_source})' if result.scenario_source else ''}  "
          f"parameter changes: {result.parameter_changes}  core: {result.core}\n")
        w("offline:\n")
        for line in iter_offline_statuses(result):
            w(line + "\n")
        if result.equal is None:
            w(f"online monitor: {result.online_statuses} statuses in the bag, none compared\n")
        elif result.equal:
            w(f"online monitor: offline == online ({result.compared} statuses compared; "
              f"online prediction pending in {result.pending_predictions}, stale in "
              f"{result.stale_predictions})\n")
        else:
            w(f"online monitor: {len(result.mismatches)} differences in {result.compared} "
              "statuses compared:\n")
            for line in result.mismatches[:20]:
                w(f"  {line}\n")
        if result.gaps:
            w(f"samples: {result.gaps} gaps in the stamps, the longest "
              f"{fmt(result.longest_gap_s, 's')}\n")
        if result.recording is not None:
            per = result.recording.get("dropped_messages", {})
            lost = ", ".join(f"{k} {v}" for k, v in per.items() if v)
            w(f"recorder: {result.dropped} messages dropped{f' ({lost})' if lost else ''}\n")
            late = {k: v for k, v in result.recording.get("missed_at_start", {}).items()
                    if v and result.recording["dropped_messages"].get(k) is not None}
            if late:
                w("recorder: subscribed after the first messages of "
                  + ", ".join(f"{k} ({v})" for k, v in late.items()) + "\n")
        if result.unmatched:
            w(f"online monitor: {result.unmatched} statuses not compared (more samples than "
              "the bag holds, or no samples key)\n")
        if report is not None:
            w(f"report: {report}\n")
    return 1 if result.equal is False or not result.complete else 0
