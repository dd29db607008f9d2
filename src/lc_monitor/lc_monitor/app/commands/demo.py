"""``lcsim demo``: the paper model's hysteresis loops and a stick/slip demonstration of the plant.

Part 1 drives the paper's hysteretic friction model (its printed parameters, sigma read as
pre-slide damping) with ``x = A sin(w t)`` for ``A > Z_b`` and ``A < Z_b`` and prints, for the
steady (second) cycle, the loop area (the energy dissipated per cycle), the largest force,
whether the model saturated into gross sliding, and a coarse ASCII plot of F versus x.

Part 2 pushes a unit mass with a slow force ramp: the displacement stays inside the pre-slide
range until the force reaches the breakaway force, then the mass breaks away; the measured
breakaway force is compared with F_s (paper model, LuGre and the static Stribeck map).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np

from friction_plant.models import FrictionModel, make_model, warm_up
from friction_plant.plant import Plant, PlantParams

NAME = "demo"
HELP = "print the paper model's hysteresis loops and a stick/slip demonstration of the plant"

PAPER_PARAMS = {"F_s": 1.0, "F_c": 0.6, "Z_b": 1e-3, "v_s": 0.01, "sigma": 100.0, "tau": 0.002}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim demo``."""
    parser.add_argument(
        "--omega", type=float, default=0.39, metavar="RAD_S",
        help="angular frequency of the displacement drive (default 0.39 rad/s, the paper's cycle)",
    )
    parser.add_argument(
        "--ramp-rate", type=float, default=0.002, metavar="N_PER_S",
        help="slope of the force ramp near breakaway (default 0.002 N/s)",
    )
    parser.add_argument("--no-plot", action="store_true", help="omit the ASCII plots")


def hysteresis_loop(
    model: FrictionModel, amplitude: float, omega: float, n: int = 4000
) -> dict[str, Any]:
    """Drive ``model`` with ``x = A sin(w t)`` for two cycles; characterise the second one.

    Returns
    -------
    dict
        ``x``, ``F`` (second cycle, end-of-step values), ``area`` (J, the dissipated energy per
        cycle, from the step-mean forces), ``max_force``, ``saturated`` (entered gross sliding).
    """
    if not (amplitude > 0.0 and math.isfinite(amplitude)):
        raise ValueError(f"amplitude must be > 0, got amplitude={amplitude!r}")
    if not (omega > 0.0 and math.isfinite(omega)):
        raise ValueError(f"omega must be > 0, got omega={omega!r}")
    period = 2.0 * math.pi / omega
    dt = period / n
    t = np.arange(1, 2 * n + 1) * dt
    x = amplitude * np.sin(omega * t)
    v = amplitude * omega * np.cos(omega * t)
    s = model.initial_state(batch=1)
    mean = np.empty(2 * n)
    end = np.empty(2 * n)
    sliding = np.zeros(2 * n, dtype=bool)
    for k in range(2 * n):
        mean[k] = model.step(s, x[k : k + 1], v[k : k + 1], dt)[0]
        end[k] = s[0, 1]
        sliding[k] = s[0, 2] == 1.0
    xs = x[n - 1 :]
    area = float(np.sum(mean[n:] * np.diff(xs)))
    return {
        "x": x[n:],
        "F": end[n:],
        "area": area,
        "max_force": float(np.max(np.abs(end[n:]))),
        "saturated": bool(sliding[n:].any()),
    }


def ascii_plot(x: np.ndarray, y: np.ndarray, width: int = 64, height: int = 17) -> list[str]:
    """A coarse character plot of y versus x (axes through zero when in range)."""
    x0, x1 = float(np.min(x)), float(np.max(x))
    y0, y1 = float(np.min(y)), float(np.max(y))
    x1 = x1 if x1 > x0 else x0 + 1.0
    y1 = y1 if y1 > y0 else y0 + 1.0
    grid = [[" "] * width for _ in range(height)]
    if y0 < 0.0 < y1:
        r = round((y1 - 0.0) / (y1 - y0) * (height - 1))
        grid[r] = ["-"] * width
    if x0 < 0.0 < x1:
        c = round((0.0 - x0) / (x1 - x0) * (width - 1))
        for row in grid:
            row[c] = "|"
    for xi, yi in zip(x, y, strict=True):
        c = round((xi - x0) / (x1 - x0) * (width - 1))
        r = round((y1 - yi) / (y1 - y0) * (height - 1))
        grid[r][c] = "*"
    return ["".join(row) for row in grid]


def breakaway_ramp(model: FrictionModel, rate: float, *, preslide: float) -> dict[str, float]:
    """Ramp u on a unit mass: quickly to 95 % of the breakaway force, then at ``rate`` N/s.

    The breakaway force is the force at which the displacement first exceeds ``preslide`` (the
    pre-slide range); ``x_at`` gives the displacement at 50 %, 90 % and 99 % of F_s.
    """
    if not (rate > 0.0 and math.isfinite(rate)):
        raise ValueError(f"ramp rate must be > 0, got rate={rate!r}")
    period = 0.005
    plant = Plant(PlantParams(mass=1.0), model)
    F_s = model.breakaway_force
    marks = {0.5: math.nan, 0.9: math.nan, 0.99: math.nan}
    u = 0.0
    broke = math.nan
    while u < 1.5 * F_s:
        u += (0.5 * F_s if u < 0.95 * F_s else rate) * period
        s = plant.step(u, period)
        for frac in marks:
            if math.isnan(marks[frac]) and u >= frac * F_s:
                marks[frac] = s.x
        if abs(s.x) > preslide:
            broke = u
            break
    return {"breakaway": broke, "F_s": F_s, **{f"x_at_{k}": v for k, v in marks.items()}}


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim demo``."""
    for name, val in (("--omega", args.omega), ("--ramp-rate", args.ramp_rate)):
        if not (math.isfinite(val) and val > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {name}={val!r}")
    t_start = time.perf_counter()
    w = sys.stdout.write
    compile_s = warm_up()
    paper = make_model("paper", **PAPER_PARAMS)
    Z_b, F_s = paper.params["Z_b"], paper.params["F_s"]
    w("lcsim demo: the paper's hysteretic friction model and the friction plant\n")
    w(f"  paper model: F_s={F_s} N, F_c={paper.params['F_c']} N, Z_b={Z_b} m, "
      f"v_s={paper.params['v_s']} m/s, sigma={paper.params['sigma']} N*s/m (pre-slide "
      f"damping), tau={paper.params['tau']} s\n")
    w(f"  pre-slide stiffness pi*F_s/(2*Z_b) = {math.pi * F_s / (2 * Z_b):.1f} N/m; "
      f"kernels ready in {compile_s:.2f} s\n\n")
    w(f"1. Hysteresis loops, x = A sin(w t), w = {args.omega} rad/s (steady second cycle)\n")
    for label, A in (("A > Z_b", 3.0 * Z_b), ("A < Z_b", 0.6 * Z_b)):
        loop = hysteresis_loop(paper, A, args.omega)
        w(f"\n  {label}: A = {A * 1e3:.2f} mm = {A / Z_b:.1f} Z_b\n")
        w(f"    loop area (energy dissipated per cycle): {loop['area'] * 1e3:.4f} mJ\n")
        w(f"    max |F|: {loop['max_force']:.4f} N   saturated at +-F_s (gross sliding): "
          f"{'yes' if loop['saturated'] else 'no'}\n")
        if loop["saturated"]:
            w("    (above F_s by the pre-slide damping sigma*v at the saturation instant, which\n"
              "     the frictional lag then carries into gross sliding)\n")
        if not args.no_plot:
            w(f"    F [{-loop['max_force']:.3f} .. {loop['max_force']:.3f} N] versus "
              f"x [{-A * 1e3:.2f} .. {A * 1e3:.2f} mm]:\n")
            for line in ascii_plot(np.asarray(loop["x"]), np.asarray(loop["F"])):
                w(f"      {line}\n")
    w(f"\n2. Stick/slip of a 1 kg mass under a force ramp ({args.ramp_rate} N/s near breakaway)\n")
    cases = (
        ("paper", paper, Z_b),
        ("lugre (canudas1995)", make_model("lugre"), 10 * 1.5 / 1e5),
        ("stribeck (static map)", make_model("stribeck"), 0.0),
    )
    for label, model, preslide in cases:
        r = breakaway_ramp(model, args.ramp_rate, preslide=preslide)
        err = (r["breakaway"] - r["F_s"]) / r["F_s"]
        w(f"\n  {label}: breakaway force measured {r['breakaway']:.4f} N vs F_s = "
          f"{r['F_s']:.4f} N ({err * 100:+.2f} %)\n")
        if label == "paper":
            w("    (the excess is the pre-slide damping sigma*v on a finite ramp; it shrinks\n"
              "     as the ramp slows: test_plant.py checks the limit)\n")
        rng = "0 (exact stick)" if preslide == 0 else f"{preslide * 1e6:.1f} um"
        w(f"    displacement at 0.5/0.9/0.99 F_s: {r['x_at_0.5'] * 1e6:.2f} / "
          f"{r['x_at_0.9'] * 1e6:.2f} / {r['x_at_0.99'] * 1e6:.2f} um (pre-slide range {rng})\n")
    w(f"\ndone in {time.perf_counter() - t_start:.1f} s\n")
    return 0
