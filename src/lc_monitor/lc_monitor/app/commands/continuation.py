"""``lcsim continue``: pseudo-arclength continuation of the hunting orbit in one scenario key,
through folds, with the branch's stability and its bifurcations (module ``continuation``:
``continue`` is a Python keyword)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    int_at_least,
    load_loop,
    positive_float,
    print_json,
)

NAME = "continue"
HELP = ("follow the periodic orbit in one scenario key (pseudo-arclength continuation through "
        "folds): the branch, its stability and the bifurcations")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim continue``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser)
    parser.add_argument(
        "--param", required=True, metavar="SECTION.KEY",
        help="the scalar scenario key to vary, as --set takes it: pid.i, pid.d, plant.mass, "
        "friction.F_s, pid.setpoint, ... (its scenario value is the start)",
    )
    parser.add_argument("--to", required=True, metavar="VALUE",
                        help="the target value of the parameter")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE",
                        help="write amplitude vs parameter (stable solid, unstable dashed, "
                        "bifurcations marked) to FILE (.png, .svg, .pdf)")
    parser.add_argument("--max-points", type=int_at_least(2), default=200, metavar="N",
                        help="branch points at most (default 200)")
    parser.add_argument("--step", type=positive_float, default=0.05, metavar="DS",
                        help="initial arclength step in the scaled unknowns (default 0.05: "
                        "about 5%% of the parameter where the orbit moves little)")
    parser.add_argument("--tol", type=positive_float, default=1e-8,
                        help="corrector target for the scaled return-map residual "
                        "(default 1e-8)")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim continue``."""
    from lc_monitor.continuation import ParameterFamily, continue_orbit
    from lc_monitor.simulate import stderr_lines

    scenario = load_loop(args)
    # a bad key or target is one line before any orbit work
    family = ParameterFamily(scenario, args.param)
    to = _target(args.to, family)
    if args.plot is not None:
        _check_plot_path(args.plot)
    max_step = max(0.5, args.step)
    branch = continue_orbit(scenario, args.param, to, step=args.step, max_step=max_step,
                            max_points=args.max_points, tol=args.tol, progress=stderr_lines())
    if args.plot is not None:
        plot_branch(branch, args.plot, scenario.units)
    if args.json:
        print_json(branch.to_dict())
        return 0
    _print(branch)
    return 0


def _target(text: str, family: Any) -> float:
    """``--to`` as a finite number at which the scenario is valid (ValueError naming it)."""
    try:
        to = float(text)
    except ValueError:
        raise ValueError(f"--to must be a number, got --to={text!r}") from None
    if not math.isfinite(to):
        raise ValueError(f"--to must be finite, got --to={text}")
    if to == family.start:
        raise ValueError(f"--to={text} equals the start value {family.key}={family.start:g}: "
                         "nothing to continue")
    try:
        family.scenario(to)
    except ValueError as err:
        raise ValueError(f"--to={text}: the scenario is invalid at {family.key}={to:g}: "
                         f"{err}") from None
    return to


def _check_plot_path(path: str) -> None:
    from pathlib import Path

    p = Path(path)
    if p.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ValueError(f"--plot must end in .png, .svg or .pdf, got --plot={path}")
    if not p.parent.exists() and str(p.parent) not in ("", "."):
        raise ValueError(f"--plot: directory {p.parent} does not exist")


def _print(branch: Any) -> None:
    from rich.markup import escape
    from rich.table import Table

    from lc_monitor.app.commands._common import console

    console = console()
    x_u = branch.position_unit
    console.print(escape(f"scenario {branch.scenario}: {branch.friction_model} friction; "
                         f"continuation of the periodic orbit in {branch.key} from "
                         f"{branch.start:g} towards {branch.to:g}"))
    table = Table(title=f"branch ({len(branch.points)} points; amplitude = half peak-to-peak)")
    table.add_column(branch.key, justify="right")
    table.add_column(escape(f"amplitude [{x_u}]"), justify="right")
    table.add_column(escape("period [s]"), justify="right")
    table.add_column("max |mu|", justify="right")
    table.add_column("stability")
    table.add_column("note")
    for p in branch.points:
        note = {"fold": "fold (refined)", "end": "at the target"}.get(p.refined, "")
        if not p.smooth:
            note = (note + "; " if note else "") + "non-smooth Jacobian"
        # a refined fold has a multiplier at +1 (to the refinement's accuracy): marginal
        verdict = ("marginal" if p.refined == "fold" else "stable" if p.stable else "UNSTABLE")
        table.add_row(f"{p.value:.6g}", f"{p.amplitude:.6g}", f"{p.period:.6g}",
                      f"{p.max_abs_multiplier:.4g}", verdict, escape(note))
    console.print(table)
    if branch.points and not branch.points[0].stable:
        console.print("note: the start orbit is unstable (the orbit search's Newton landed on the "
                      "unstable companion and a simulation from the initial state found no "
                      "stable cycle); to start from the hunting cycle, start the loop near it, "
                      "e.g. --set plant.x0=<just below the setpoint>")
    if branch.bifurcations:
        bt = Table(title="bifurcations")
        bt.add_column("kind")
        bt.add_column(branch.key, justify="right")
        bt.add_column(escape(f"amplitude [{x_u}]"), justify="right")
        bt.add_column(escape("period [s]"), justify="right")
        bt.add_column("description")
        for b in branch.bifurcations:
            bt.add_row(b.kind, f"{b.value:.6g}", f"{b.amplitude:.5g}", f"{b.period:.5g}",
                       escape(b.description))
        console.print(bt)
    else:
        console.print("bifurcations: none on this branch")
    console.print(escape(f"end: {branch.end} ({branch.end_reason}); {branch.evaluations} "
                         f"periods integrated, wall time {branch.wall_time:.2f} s"))


def plot_branch(branch: Any, path: str, units: Any) -> None:
    """Amplitude vs parameter: stable solid, unstable dashed, bifurcations marked (``units``:
    the loop's :class:`~lc_monitor.units.Units`, for the axis labels)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    pts = branch.points
    # one line per run of equal stability, joined at the switch so the curve is unbroken
    start = 0
    for k in range(1, len(pts) + 1):
        if k == len(pts) or pts[k].stable != pts[start].stable:
            seg = pts[start : min(k + 1, len(pts))]
            ax.plot([p.value for p in seg], [p.amplitude for p in seg],
                    "-" if pts[start].stable else "--", color="C0" if pts[start].stable else "C3",
                    label=None)
            start = k
    ax.plot([], [], "-", color="C0", label="stable orbit")
    ax.plot([], [], "--", color="C3", label="unstable orbit")
    markers = {"fold": ("o", "k", "fold"), "period_doubling": ("s", "C2", "period doubling"),
               "neimark_sacker": ("D", "C4", "Neimark-Sacker"), "grazing": ("^", "C1", "grazing"),
               "nonsmooth_turn": ("v", "C1", "non-smooth turn"), "lost": ("x", "C3", "orbit lost")}
    seen: set[str] = set()
    for b in branch.bifurcations:
        m, c, label = markers[b.kind]
        amp = b.amplitude if math.isfinite(b.amplitude) else pts[-1].amplitude
        ax.plot([b.value], [amp], m, color=c, ms=7, ls="none",
                label=label if b.kind not in seen else None)
        seen.add(b.kind)
    ax.set_xlabel(f"{branch.key} [{units.of_key(branch.key)}]")
    ax.set_ylabel(f"amplitude, half peak-to-peak [{branch.position_unit}]")
    ax.set_title(f"{branch.scenario}: periodic orbit continued in {branch.key}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
