"""``lcsim tune``: the nearest gain set that removes the hunting while keeping a property of the
linear loop, and the classic remedies on the same loop with their cost (:mod:`lc_monitor.tune`)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    fmt,
    load_loop,
    positive_float,
    print_json,
)

NAME = "tune"
HELP = "which gains stop the hunting (nearest in log-gain space), and the classic remedies"

_UNITS = {"crossover": "rad/s", "phase-margin": "deg", "settling": "s"}


def _fraction(text: str) -> float:
    value = positive_float(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"must be < 1, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim tune``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--keep", choices=("crossover", "phase-margin", "settling"),
                        default="phase-margin",
                        help="the linear loop's property to keep (default phase-margin)")
    parser.add_argument("--tolerance", type=_fraction, default=0.1, metavar="FRACTION",
                        help="relative change of the kept property allowed (default 0.1)")
    parser.add_argument("--max-factor", type=positive_float, default=30.0, metavar="K",
                        help="largest factor on the gains searched (default 30)")
    parser.add_argument("--tol", type=positive_float, default=None, metavar="M",
                        help="position tolerance of 'settled' (default 1e-3 of the step)")
    parser.add_argument("--max-duration", type=positive_float, default=4000.0, metavar="S",
                        help="longest run of one decision; beyond it: undecided (default 4000)")
    parser.add_argument("--no-remedies", action="store_true",
                        help="skip the classic remedies table")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim tune``."""
    from lc_monitor.app.errors import CliError
    from lc_monitor.simulate import stderr_lines
    from lc_monitor.tune import remedies, tune

    if args.max_factor <= 1.0:
        raise CliError(f"--max-factor must be > 1, got {args.max_factor:g}")
    scenario = load_loop(args)
    progress = stderr_lines()
    res = tune(scenario, keep=args.keep, tolerance=args.tolerance, max_factor=args.max_factor,
               tol=args.tol, max_duration=args.max_duration, progress=progress)
    rem = [] if args.no_remedies else remedies(
        scenario, res.original, tol=args.tol, max_duration=args.max_duration, progress=progress)
    out = {"scenario": scenario.name, **res.to_dict(), "remedies": [r.to_dict() for r in rem]}
    if args.json:
        print_json(out)
        return 0
    _print(scenario, res, rem, args.keep)
    return 0


def _cell(value: float | None, unit: str = "", digits: int = 4) -> str:
    return "-" if value is None or not math.isfinite(value) else fmt(float(value), unit, digits)


def _print(scenario: Any, res: Any, rem: list[Any], keep: str) -> None:
    from rich.table import Table

    from lc_monitor.app.commands._common import console

    con = console()
    xu = scenario.units.position
    o = res.original
    p, i, d = res.original_gains
    con.print(f"scenario {scenario.name}: {scenario.friction_model} friction, PID p={p:g} "
              f"i={i:g} d={d:g}")
    if o.status == "hunting":
        con.print(f"original loop: hunting, amplitude {_cell(o.amplitude, xu)}, period "
                  f"{_cell(o.period, 's')} (sampled run of {o.duration:.4g} s)")
    else:
        con.print(f"original loop: {o.status} {o.reason}")
    ku = _UNITS[keep]
    con.print(f"kept property: {keep} of the linear loop = {_cell(res.kept_before, ku)} "
              f"(tolerance {res.tolerance:.0%}); metric: distance of ln(p, i, d)")
    if res.found:
        tp, ti, td = res.gains
        ev = res.tuned
        orb = ev.orbit or {}
        sw = ev.switched
        con.print(f"tuned gains: p={tp:.4g} i={ti:.4g} d={td:.4g} (x{tp / p:.3g}, x{ti / i:.3g}, "
                  f"x{td / d:.3g}), distance {res.distance:.3g}, {keep} "
                  f"{_cell(res.kept_after, ku)} ({res.kept_after / res.kept_before - 1:+.1%})")
        con.print(f"  confirmed: sampled run from rest of {ev.from_rest.duration:.4g} s (>= 10 "
                  f"periods of the slowest cycle, {ev.from_rest.slowest_period:.3g} s) settles, "
                  f"error {_cell(ev.steady_state_error, xu)}, settling time "
                  f"{_cell(ev.settling_time, 's')}; switched on while hunting: "
                  f"{sw.status if sw else '-'}; orbit search: "
                  + ("no periodic orbit" if not orb.get("found") else
                     f"orbit with max |mu| = {_cell(orb.get('max_abs_multiplier'), '', 3)}: "
                     + ("stable" if orb.get("stable_orbit") else "unstable")))
    else:
        con.print(f"tuned gains: none ({res.reason})")
    con.print(f"search: {res.evaluations} runs along {len(res.rays)} directions")
    if not rem:
        return
    table = Table(title="classic remedies on the same loop")
    for col in ("remedy", "parameter", "hunting amplitude", "steady-state error",
                "settling time", "note"):
        table.add_column(col)
    for r in rem:
        ev = r.evaluation
        amp = (_cell(ev.amplitude, xu) if ev.status == "hunting" else
               "none" if ev.status == "settled" else ev.status)
        table.add_row(r.remedy, r.parameter, amp, _cell(ev.steady_state_error, xu),
                      _cell(ev.settling_time, "s"), r.note)
    con.print(table)
