"""``lcsim identify BAG``: a joint's inertia and friction from a recording, with uncertainties,
written as a scenario file; the identified loop's exact orbit beside the cycle in the bag."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from lc_monitor.app.commands._common import CYCLE_MARGIN, fmt, print_json

NAME = "identify"
HELP = ("identify a joint's inertia and friction from a recorded bag (position, effort), with "
        "uncertainties; write a scenario; check the cycle it predicts against the recorded one")


EPILOG = """exit status:
  0  identified; the identified loop's cycle (exact orbit) agrees with the one in the bag within
     the margin, neither has a cycle, or the check was skipped (--no-check, no complete loop)
  1  identified (and written with --out), but the check disagrees: the cycle differs by more
     than the margin in amplitude or period, or one of the two has a cycle and the other none
     (as lcsim analyze --scenario uses 1 for a difference)
  2  bad input: missing/damaged bag, no joint, position or effort, too few slip phases, bad
     options"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim identify``."""
    from lc_monitor.identify import IDENT_MODELS

    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter

    parser.add_argument("bag", metavar="BAG", help="bag folder (with metadata.yaml) or .mcap file")
    parser.add_argument("--topic", default=None, metavar="T",
                        help="sensor_msgs/msg/JointState topic (default as lcsim analyze)")
    parser.add_argument("--joint", default=None, metavar="NAME",
                        help="the joint to identify (default: the scenario's, else the first)")
    parser.add_argument("--model", choices=IDENT_MODELS, default="auto",
                        help="friction model to fit and write (auto = stribeck: the static "
                        "curve; lugre also fits the pre-sliding parameters, much slower)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="SECTION.KEY=VALUE",
                        help="a value of the written scenario, e.g. the controller when the bag "
                        "stores none: --set pid.p=3 --set pid.i=4 --set pid.d=6 "
                        "--set pid.setpoint=1")
    parser.add_argument("--out", default=None, metavar="FILE.yaml",
                        help="write the identified scenario (ROS 2 parameters file)")
    parser.add_argument("--bootstrap", type=int, default=10, metavar="N",
                        help="bootstrap resamplings of the slip windows (default 10; 0: none)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    parser.add_argument("--no-check", dest="check", action="store_false",
                        help="skip the closed-loop check (the identified loop's orbit)")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="write an HTML report (index.html + PNGs) into DIR")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _effort(res: Any, bag: str, topic: str | None) -> tuple[Any, str]:
    """The applied effort per sample: JointState effort, else the recorded joint_commands."""
    import numpy as np

    from lc_monitor.app.errors import CliError

    if res.effort is not None and res.effort.size == res.t.size and np.isfinite(res.effort).any():
        return res.effort, f"{res.topic} effort"
    from lc_monitor.recording.reader import open_bag

    b = open_bag(bag)
    cmds = [n for n, tp in b.topics.items() if tp.type == "sensor_msgs/msg/JointState"
            and n.rstrip("/").rsplit("/", 1)[-1] == "joint_commands"]
    if not cmds:
        raise CliError(f"bag {bag}: no effort of joint {res.joint} (neither {res.topic} effort "
                       "nor a joint_commands topic): the applied force is needed")
    from friction_plant.cdr import JointStateDecoder

    decode = JointStateDecoder()
    stamps: list[int] = []
    efforts: list[float] = []
    for m in b.messages([cmds[0]]):
        sec, nsec, names, _pos, _vel, eff = decode(m.data)
        if res.joint in names:
            i = names.index(res.joint)
            if i < len(eff):
                stamps.append(sec * 1_000_000_000 + nsec or m.log_time_ns)
                efforts.append(float(eff[i]))
    if not efforts:
        raise CliError(f"bag {bag}: {cmds[0]} has no effort of joint {res.joint}")
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    tc = np.asarray(stamps, dtype=np.int64)[order]
    ec = np.asarray(efforts)[order]
    # Commands carry the stamp of the state they answer: the last one at or before each sample.
    ts = (res.first_stamp_ns + np.round(res.t * 1e9)).astype(np.int64)
    i = np.searchsorted(tc, ts, side="right") - 1
    u = np.where(i >= 0, ec[np.clip(i, 0, None)], np.nan)
    return u, f"{cmds[0]} effort"


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim identify``."""
    import numpy as np

    from lc_monitor.app.errors import CliError
    from lc_monitor.identify import closed_loop_check, identified_sections, identify
    from lc_monitor.monitor.offline import analyze_bag
    from lc_monitor.scenario import apply_overrides, scenario_from_sections, sections_yaml

    if args.bootstrap < 0:
        raise CliError(f"--bootstrap must be >= 0, got {args.bootstrap}")
    if args.report is not None and Path(args.report).exists() and not Path(args.report).is_dir():
        raise CliError(f"--report {args.report} exists and is not a folder")
    try:
        res = analyze_bag(args.bag, topic=args.topic, joint=args.joint, predict=False)
    except OSError as err:   # e.g. a name too long for the file system: not a bag we can open
        raise CliError(f"cannot open bag {args.bag[:80]!r}: {err.strerror or err}") from None
    u, effort_source = _effort(res, args.bag, args.topic)
    ident = identify(res.t, res.x, u, res.v, model=args.model, bootstrap=args.bootstrap,
                     seed=args.seed)
    period = float(np.median(np.diff(res.t)))
    base = res.scenario.sections if res.scenario is not None else None
    sections = identified_sections(ident, base, control_period=period, joint_name=res.joint)
    sections = apply_overrides(sections, args.overrides)
    out: dict[str, Any] = {"bag": args.bag, "joint": res.joint, "topic": res.topic,
                           "effort_source": effort_source,
                           "controller_source": ("the bag's stored scenario" if base else
                                                 "--set" if args.overrides else None),
                           "parameter_changes": res.parameter_changes,
                           "identification": ident.to_dict()}
    if res.parameter_changes and base:
        out["warning"] = (f"{res.parameter_changes} parameter change(s) recorded on "
                          "/parameter_events: the written controller is the stored scenario's, "
                          "as the run started")
    scenario = None
    try:
        scenario = scenario_from_sections(sections, Path(args.out).stem if args.out
                                          else "identified")
    except ValueError as err:
        if args.out:
            raise CliError(f"the identified scenario is incomplete ({err}); give the "
                           "controller with --set pid.p=... --set pid.i=... --set pid.d=... "
                           "--set pid.setpoint=...") from None
        out["check_skipped"] = f"no complete loop: {err}"
    if args.out:
        text = sections_yaml(sections, Path(args.out).stem)
        lines = [f"# identified by lcsim identify from {args.bag} (joint {res.joint}, "
                 f"{ident.model} friction)"]
        for name, e in ident.estimates.items():
            lines.append(f"#   {name}: " + (f"{e.value:.6g} +- {fmt(e.std)}" if e.identifiable
                                             else f"not identifiable ({e.reason})"))
        Path(args.out).write_text("\n".join(lines) + "\n" + text)
        out["written"] = args.out
    if scenario is not None and args.check:
        chk = closed_loop_check(scenario, res.t, res.x)
        errs = [abs(chk[k]) for k in ("amplitude_rel_error", "period_rel_error") if k in chk]
        chk["margin"] = CYCLE_MARGIN
        if errs:
            chk["agrees"] = max(errs) <= CYCLE_MARGIN
        else:   # compared only as "a cycle or none" (a step response: neither should have one)
            chk["agrees"] = not chk["measured"]["detected"] and not chk["predicted"]["found"]
        out["closed_loop"] = chk
    if args.report:
        from lc_monitor.app.identify_report import write_identify_report

        try:
            out["report"] = str(write_identify_report(out, ident, args.report,
                                                      res.units))
        except OSError as err:
            raise CliError(f"cannot write the report into {args.report}: "
                           f"{err.strerror or err}") from None
    status = 1 if out.get("closed_loop", {}).get("agrees") is False else 0
    if args.json:
        print_json(out)
        return status
    _print(out, ident)
    return status


def _print(out: dict[str, Any], ident: Any) -> None:
    w = sys.stdout.write
    w(f"bag {out['bag']}: joint {out['joint']} on {out['topic']}, {ident.samples} samples; "
      f"effort from {out['effort_source']}; velocity {ident.velocity_source}\n")
    w(f"model {ident.model}: {ident.windows} slip windows, {ident.breakaways} breakaway ramps, "
      f"position resolution {ident.position_resolution:.2g}\n")
    for name, e in ident.estimates.items():
        if e.identifiable:
            ci = f" [{e.ci95[0]:.6g}, {e.ci95[1]:.6g}]" if e.ci95 else ""
            w(f"  {name:7s} {e.value:.6g} ± {fmt(e.std, digits=2)}{ci} {e.unit}\n")
        else:
            w(f"  {name:7s} not identifiable from these data: {e.reason}\n")
    w(f"fit: NRMSE {ident.nrmse_holdout:.3g} on the held-out last quarter of the windows, "
      f"{ident.nrmse_fit:.3g} on all; {ident.wall_time:.2f} s wall\n")
    for note in ident.notes:
        w(f"note: {note}\n")
    if "warning" in out:
        w(f"warning: {out['warning']}\n")
    if "written" in out:
        w(f"scenario written to {out['written']}\n")
    chk = out.get("closed_loop")
    if chk:
        m, p = chk["measured"], chk["predicted"]
        w(f"closed loop: measured cycle amplitude {fmt(m['amplitude'])}, period "
          f"{fmt(m['period'], 's')}; identified model's orbit ")
        if p["found"]:
            w(f"amplitude {fmt(p['amplitude'])}, period {fmt(p['period'], 's')}\n")
        else:
            w(f"none ({p['reason']})\n")
        if "amplitude_rel_error" in chk:
            verdict = "agrees" if chk["agrees"] else "DISAGREES"
            w(f"  relative errors: amplitude {chk['amplitude_rel_error']:+.2%}, period "
              f"{chk['period_rel_error']:+.2%} -> {verdict} (margin {chk['margin']:.0%})\n")
    elif "check_skipped" in out:
        w(f"closed-loop check skipped: {out['check_skipped']}\n")
    if "report" in out:
        w(f"report: {out['report']}\n")

