"""``lcsim simulate``: the in-process closed loop and its limit-cycle measurement."""

from __future__ import annotations

import argparse
import sys

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    fmt,
    load_loop,
    print_json,
)

NAME = "simulate"
HELP = "simulate plant + PID in-process and measure the limit cycle"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim simulate``."""
    add_scenario_arguments(parser)
    add_joint_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--plot", metavar="FILE", help="write a PNG of the time series and F-x loop"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim simulate``."""
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.simulate import plot_simulation, simulate, stderr_progress

    scenario = load_loop(args)
    result = simulate(scenario, args.duration, progress=stderr_progress())
    measured = measure_limit_cycle(result.t, result.x)
    lc = measured.to_dict()
    if args.plot:
        orbit = None
        if measured.detected:   # the prediction beside the measurement (well under a second)
            from lc_monitor.orbit import find_orbit

            orbit = find_orbit(scenario, waveform_points=0)
        plot_simulation(result, args.plot, measured, orbit)
    final = {"x": float(result.x[-1]), "v": float(result.v[-1]), "u": float(result.u[-1])}
    out = {
        "scenario": scenario.name,
        "parameters": scenario.flat_parameters(),
        "limit_cycle": lc,
        "duration": float(result.t[-1]),
        "samples": len(result.t),
        "control_period": scenario.control_period,
        "final": final,
        "wall_time": result.wall_time,
        "amplitude_convention": "amplitude = half peak-to-peak of position; peak_to_peak = full",
    }
    if args.json:
        print_json(out)
        return 0
    w = sys.stdout.write
    u = scenario.units
    x_u, v_u = u.suffix("position"), u.suffix("velocity")
    w(f"scenario {scenario.name}: {scenario.friction_model} friction, mass "
      f"{scenario.mass}{u.suffix('mass')}, "
      f"PID p={scenario.gains.p} i={scenario.gains.i} d={scenario.gains.d}, "
      f"setpoint {scenario.setpoint}{x_u}\n")
    w(f"simulated {out['duration']:.3f} s in {result.wall_time:.2f} s wall "
      f"({out['samples']} samples at {1 / scenario.control_period:.0f} Hz)\n")
    if lc["detected"]:
        w("sustained limit cycle: YES\n")
        w(f"  amplitude (half peak-to-peak) {fmt(lc['amplitude'], u.position)}, "
          f"peak-to-peak {fmt(lc['peak_to_peak'], u.position)}, "
          f"mean {fmt(lc['mean'], u.position)}\n")
        w(f"  period {fmt(lc['period'], 's')} (± {fmt(lc.get('period_std'), 's', 2)}), "
          f"omega {fmt(lc['omega'], 'rad/s')}, cycles used {lc['cycles']}, "
          f"harmonic ratio {fmt(lc['harmonic_ratio'])}\n")
    else:
        w("sustained limit cycle: no\n")
        w(f"  final position {final['x']:.6g}{x_u} (setpoint {scenario.setpoint}{x_u}), "
          f"velocity {final['v']:.3g}{v_u}\n")
    if args.plot:
        w(f"plot written to {args.plot}\n")
    return 0
