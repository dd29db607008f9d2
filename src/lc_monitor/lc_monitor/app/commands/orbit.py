"""``lcsim orbit``: the exact periodic orbit of the closed loop by shooting, with Floquet
multipliers; ``--check`` measures its error against truths that do not share its integrator (an
independent ``solve_ivp`` orbit of the loop's ODE where the friction model has one, and substep
halving for every model) and runs a long simulation of the same loop; ``--sampled`` compares it
with the sampled lock-step simulation."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    fmt,
    load_loop,
    positive_float,
    print_json,
)

NAME = "orbit"
HELP = "find the exact periodic orbit (shooting + Floquet multipliers) of the closed loop"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim orbit``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--check", action="store_true",
        help="also measure the orbit's error: against the periodic orbit of an independent "
        "solve_ivp ODE of the loop (LuGre, Dahl) and by substep halving (Richardson, every "
        "model); and run a long simulation of the same loop from the initial state",
    )
    parser.add_argument(
        "--sampled", action="store_true",
        help="also run the sampled lock-step `simulate` and report how far it is from the orbit",
    )
    parser.add_argument(
        "--better", action="store_true",
        help="also predict the cycle with the better-than-DF stick-slip map and report its "
        "error against the orbit",
    )
    parser.add_argument(
        "--tol", type=positive_float, default=1e-9,
        help="Newton target for the scaled return-map residual (default 1e-9)",
    )
    parser.add_argument(
        "--accept-tol", type=positive_float, default=1e-5, metavar="TOL",
        help="residual up to which an orbit is still accepted when Newton stalls above --tol "
        "(default 1e-5: the fixed-step integrator snaps events to substeps, so models with "
        "discrete memory have no exact fixed point closer than ~1e-7..1e-6)",
    )


def _long_simulation(orbit: Any, scenario: Any) -> dict[str, Any]:
    from lc_monitor.orbit import simulate_continuous

    run = simulate_continuous(scenario, scenario.duration, orbit.section_level)
    if run.periods.size < 1:
        return {"cycles": 0, "reason": "the long simulation completed no cycle"}
    return {
        "duration": scenario.duration,
        "cycles": run.crossings - 1,
        "period": float(run.periods[-1]),
        "amplitude": float(run.amplitudes[-1]),
        "period_rel_diff": float(run.periods[-1] / orbit.period - 1.0),
        "amplitude_rel_diff": float(run.amplitudes[-1] / orbit.amplitude - 1.0),
        "wall_time": run.wall_time,
    }


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim orbit``."""
    from lc_monitor.orbit import compare_sampled, find_orbit
    from lc_monitor.simulate import stderr_lines

    scenario = load_loop(args)
    if args.accept_tol < args.tol:
        raise ValueError(f"--accept-tol must be >= --tol, got --accept-tol {args.accept_tol:g} "
                         f"< --tol {args.tol:g}")
    orbit = find_orbit(scenario, tol=args.tol, accept_tol=args.accept_tol, waveform_points=0,
                       progress=stderr_lines())
    out = orbit.to_dict()
    if orbit.found and args.check:
        from lc_monitor.orbit import check_orbit

        out["check"] = check_orbit(orbit, scenario).to_dict()
        out["long_simulation"] = _long_simulation(orbit, scenario)
    if orbit.found and args.sampled:
        from lc_monitor.simulate import stderr_progress

        out["sampled_simulation"] = compare_sampled(orbit, scenario, progress=stderr_progress())
    if args.better:
        from lc_monitor.stickslip import stick_slip_cycle

        try:
            ss = stick_slip_cycle(scenario)
        except ValueError as err:  # e.g. an integrator dead band: the map has none
            ss, hd = None, {"found": False, "applicable": False, "reason": str(err)}
        else:
            hd = ss.to_dict()
        if orbit.found and ss is not None and ss.found:
            hd["amplitude_rel_error"] = ss.amplitude / orbit.amplitude - 1.0
            hd["period_rel_error"] = ss.period / orbit.period - 1.0
        out["stick_slip_map"] = hd
    if args.json:
        print_json(out)
        return 0
    w = sys.stdout.write
    u = scenario.units
    x_u = u.position
    w(f"scenario {scenario.name}: {scenario.friction_model} friction, mass "
      f"{scenario.mass}{u.suffix('mass')}, "
      f"PID p={scenario.gains.p} i={scenario.gains.i} d={scenario.gains.d}\n")
    w("formulation: continuous-time closed loop (PID integrated with the plant, substep "
      f"{fmt(orbit.substep, 's')}), Poincare section x = mid-level, upward\n")
    if not orbit.found:
        w(f"periodic orbit: none ({orbit.reason})\n")
        w(f"wall time {orbit.wall_time:.2f} s\n")
        return 0
    w(f"periodic orbit: period {fmt(orbit.period, 's', 9)}, omega {fmt(orbit.omega, 'rad/s', 7)}\n")
    w(f"  amplitude (half peak-to-peak) {fmt(orbit.amplitude, x_u, 8)}, peak-to-peak "
      f"{fmt(orbit.peak_to_peak, x_u, 8)}, mean {fmt(orbit.mean, x_u, 10)}\n")
    mults = ", ".join(f"{abs(m):.3g}" for m in orbit.multipliers)
    verdict = "stable" if orbit.stable else "UNSTABLE"
    w(f"  Floquet multipliers |mu|: {mults} -> {verdict}\n")
    start = ("seeded by the stick-slip map" if orbit.start_method == "stick-slip map"
             else f"after a {orbit.start_time:.4g} s start-up simulation")
    w(f"  Newton iterations {orbit.iterations}, residual {orbit.residual:.2g}, "
      f"{orbit.evaluations} periods integrated, {start}, wall time {orbit.wall_time:.2f} s\n")
    w(f"  {_convergence(orbit)}\n")
    if "check" in out:
        _write_check(w, out["check"], orbit)
    if "long_simulation" in out:
        ls = out["long_simulation"]
        if ls.get("cycles", 0):
            w(f"long simulation of the same loop, same integrator ({ls['duration']:.4g} s from the "
              f"initial state, {ls['cycles']} cycles, {ls['wall_time']:.2f} s wall): period "
              f"{ls['period_rel_diff']:+.2e}, amplitude {ls['amplitude_rel_diff']:+.2e} relative "
              "to the orbit (shows the orbit is the cycle the loop settles on; shares the "
              "substep's error, so it cannot measure it)\n")
    if "sampled_simulation" in out:
        ss = out["sampled_simulation"]
        if "period_rel_diff" in ss:
            w(f"sampled lock-step simulate (T = {ss['control_period']:g} s ZOH): amplitude "
              f"{fmt(ss['amplitude'], x_u)} ({ss['amplitude_rel_diff']:+.2%}), period "
              f"{fmt(ss['period'], 's')} ({ss['period_rel_diff']:+.2%}) vs the orbit\n")
        else:
            w("sampled lock-step simulate: no sustained cycle detected\n")
    if "stick_slip_map" in out:
        hd = out["stick_slip_map"]
        if hd.get("found"):
            w(f"stick-slip map (better than the DF): amplitude {fmt(hd['amplitude'], x_u)} "
              f"({hd.get('amplitude_rel_error', float('nan')):+.2%}), period "
              f"{fmt(hd['period'], 's')} ({hd.get('period_rel_error', float('nan')):+.2%})"
              " vs the orbit\n")
        elif hd.get("applicable") is False:
            w(f"stick-slip map: not applicable ({hd.get('reason', '')})\n")
        else:
            w(f"stick-slip map: no cycle ({hd.get('reason', '')})\n")
    return 0


def _convergence(orbit: Any) -> str:
    """Whether Newton reached --tol, or the orbit was accepted below --accept-tol."""
    if orbit.converged:
        return f"converged: residual {orbit.residual:.2g} <= tol {orbit.tol:g}"
    return (f"not converged to tol {orbit.tol:g}; accepted: residual {orbit.residual:.2g} <= "
            f"accept_tol {orbit.accept_tol:g} (Newton stalled at the fixed-step map's event "
            "jumps; period and amplitude are accurate to about the residual)")


def _write_check(w: Any, ck: dict[str, Any], orbit: Any) -> None:
    rich = ck["richardson"]
    ref = ck["reference"]
    T, A = orbit.period, orbit.amplitude
    if ref["method"] is not None:
        w(f"check 1, independent reference: the periodic orbit of the same loop written as an ODE "
          f"from the {ck['friction_model']} equations (Python, not the compiled kernels), "
          f"{ref['method']}, Newton from the orbit's section state ({ref['iterations']} periods, "
          f"residual {ref['residual']:.2g}{'' if ref['converged'] else ' NOT CONVERGED'}, "
          f"{ref['wall_time']:.2f} s wall)\n")
        w(f"  reference period {fmt(ref['period'], 's', 10)}, amplitude "
          f"{fmt(ref['amplitude'], 'm', 9)}\n")
        dT, dA = ref["period_error"], ref["amplitude_error"]
        w(f"  orbit - reference: period {dT:+.3e} s ({dT / T:+.2e} rel), amplitude {dA:+.3e} m "
          f"({dA / A:+.2e} rel)\n")
    else:
        w(f"check 1, independent reference: none ({ref['reason']})\n")
    def how(key: str) -> str:
        return ("1.25 x Richardson" if rich[f"asymptotic_{key}"]
                else "NOT asymptotic (not monotone, or order outside 0.5..4): 3 x the largest "
                "difference")

    subs = ", ".join(f"{h:g}" for h in rich["substeps"])
    w(f"check 2, substep halving: orbits at substeps {subs} s, observed order "
      f"{rich['order_period']:.3g} (period; {how('period')}) / {rich['order_amplitude']:.3g} "
      f"(amplitude; {how('amplitude')}), {rich['wall_time']:.2f} s wall\n")
    w(f"  discretisation error of the orbit <= period {rich['discretisation_error_period']:.3e} s "
      f"({rich['discretisation_error_period'] / T:.2e} rel), amplitude "
      f"{rich['discretisation_error_amplitude']:.3e} m "
      f"({rich['discretisation_error_amplitude'] / A:.2e} rel); Newton residual "
      f"{ck['residual']:.2g}\n")
    if ref["method"] is not None:
        covers = "yes" if ref["bound_covers_reference"] else "NO"
        rT = _ratio(rich["discretisation_error_period"], ref["period_error"])
        rA = _ratio(rich["discretisation_error_amplitude"], ref["amplitude_error"])
        w(f"  does the substep-halving bound cover the error against the reference? {covers} "
          f"(bound / error: period {rT}, amplitude {rA})\n")


def _ratio(bound: float, err: float) -> str:
    return f"{bound / abs(err):.3g}" if err != 0.0 else "inf"
