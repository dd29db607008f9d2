"""``lcsim predict``: the limit cycle by every method we own, each labelled: the exact orbit
(shooting, Floquet stability; mass/PID loops), the stick-slip event map with its error against the
orbit, and the describing function (all roots with stability, filter and validity, or no
intersection with the closest approach). A multi-joint scenario is predicted joint by joint (every
joint, or the one ``--joint`` names): its joints are independent loops."""

from __future__ import annotations

import argparse
from typing import Any

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    json_safe,
    load_file,
    print_json,
)

NAME = "predict"
HELP = ("predict the limit cycle: exact orbit, stick-slip map and describing functions "
        "G(jw) N(A, w) = -1 (all roots, Loeb)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim predict``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser, every=True)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE",
                        help="write the Nyquist plot of G with the -1/N loci (PNG or SVG)")
    parser.add_argument("--input", choices=("position", "velocity", "both"), default="both",
                        help="friction input variable(s) to analyse (default both)")
    parser.add_argument("--sampled", action="store_true",
                        help="use the sampled controller (ZOH, discrete PID at control_period)")
    parser.add_argument("--no-eq23", dest="eq23", action="store_false",
                        help="paper model: do not also solve with the paper's printed eq. 23")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim predict``."""
    from lc_monitor.app.errors import CliError
    from lc_monitor.predict import plot_prediction, predict_cycles
    from lc_monitor.simulate import stderr_lines

    sf = load_file(args)
    loops = [sf.joint(args.joint)] if args.joint is not None or not sf.multi_joint \
        else list(sf.joints.values())
    if args.plot and len(loops) > 1:
        raise CliError(f"--plot draws one loop: choose a joint of scenario {sf.name} with "
                       f"--joint NAME ({', '.join(sf.joints)})")
    inputs = ("position", "velocity") if args.input == "both" else (args.input,)
    results = []
    for scenario in loops:
        cycles = predict_cycles(scenario, inputs=inputs, sampled=args.sampled,
                                paper_eq23=args.eq23, progress=stderr_lines())
        results.append((scenario, cycles))
        if args.plot:
            plot_prediction(cycles.df, args.plot)
    if args.json:
        if sf.multi_joint and args.joint is None:
            print_json(json_safe({"scenario": sf.name, "joints": {
                s.name.rsplit("/", 1)[-1]: c.to_dict() for s, c in results}}))
        else:
            print_json(json_safe(results[0][1].to_dict()))
        return 0
    for scenario, cycles in results:
        _print(scenario, cycles, args.plot)
    return 0


def _print(scenario: Any, cycles: Any, plot: str | None) -> None:
    from lc_monitor.predict import ORBIT_METHOD, STICK_SLIP_METHOD

    result = cycles.df
    u = scenario.units
    x_u, v_u = (f" {u.position}" if u.position else ""), (f" {u.velocity}" if u.velocity else "")
    print(f"scenario {result.scenario}: box A in [{result.box['amplitude'][0]:g}, "
          f"{result.box['amplitude'][1]:g}]{x_u}, w in [{result.box['omega'][0]:g}, "
          f"{result.box['omega'][1]:g}] rad/s ({result.elapsed:.2f} s)")
    orbit, ss = cycles.orbit, cycles.stick_slip
    if orbit is not None:
        if orbit.found:
            print(f"  {ORBIT_METHOD:16s} {'':8s} A = {orbit.amplitude:.6g}{x_u}, "
                  f"w = {orbit.omega:.6g} rad/s, T = {orbit.period:.5g} s, "
                  f"{'stable' if orbit.stable else 'UNSTABLE'} (Floquet max |mu| "
                  f"{orbit.max_multiplier:.3g}; exact periodic orbit of the continuous loop, "
                  f"{orbit.wall_time:.2f} s)")
        else:
            print(f"  {ORBIT_METHOD:16s} {'':8s} none: {orbit.reason}")
    if ss is not None and ss.found:
        err = cycles.error_vs_orbit
        vs = ("" if err is None else f"; error vs orbit: amplitude {err['amplitude']:+.1%}, "
              f"period {err['period']:+.1%}")
        vs += "".join(f"; {n}" for n in ss.notes)
        print(f"  {STICK_SLIP_METHOD:16s} {'':8s} A = {ss.amplitude:.6g}{x_u}, "
              f"w = {ss.omega:.6g} rad/s, T = {ss.period:.5g} s, "
              f"{'stable' if ss.stable else 'UNSTABLE'} (fast estimate{vs})")
    elif ss is not None or cycles.stick_slip_error:
        why = ss.reason if ss is not None else cycles.stick_slip_error
        print(f"  {STICK_SLIP_METHOD:16s} {'':8s} none: {why}")
    for e in result.estimates:
        amp = (f"A = {e.amplitude:.6g}{x_u}" if e.input == "position" else
               f"A_v = {e.amplitude:.6g}{v_u} (A_x = {e.position_amplitude:.6g}{x_u})")
        verdict = (f"{'stable' if e.stable else 'UNSTABLE'}, "
                   f"{'reliable' if e.reliable else 'unreliable'} (distortion {e.distortion:.3g})")
        if not e.valid:
            verdict = f"INVALID: {e.invalid_reason} [Loeb: {verdict}]"
        print(f"  {e.method:16s} {e.input:8s} {amp}, w = {e.omega:.6g} rad/s, "
              f"T = {e.period:.5g} s, {verdict}")
    for n in result.no_intersection:
        edge = f" [ON THE {n.on_edge} EDGE]" if n.on_edge else ""
        print(f"  {n.method:16s} {n.input:8s} no intersection{edge}: {n.reason}")
    for note in result.notes:
        print(f"  note: {note}")
    if plot:
        print(f"  plot: {plot}")
