"""``lcsim bench``: the speed targets, measured in one run on this machine."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import traceback

from lc_monitor.app.bench import AREAS, module_of
from lc_monitor.app.commands._common import fmt, print_json

NAME = "bench"
HELP = "run the benchmarks (speed targets) and report measured ratios"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim bench``."""
    parser.add_argument(
        "areas", nargs="*", metavar="AREA",
        help=f"areas to run (default all): {', '.join(AREAS)}",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim bench``."""
    areas = args.areas or list(AREAS)
    unknown = [a for a in areas if a not in AREAS]
    if unknown:
        raise ValueError(f"unknown benchmark area '{unknown[0]}' (known: {', '.join(AREAS)})")
    results: list[dict] = []
    for area in areas:
        module = importlib.import_module(module_of(area))
        for bench in module.BENCHMARKS:
            start = time.perf_counter()
            try:
                res = dict(bench())
            except Exception as err:
                # one failing benchmark is reported (with its traceback) and the others still run
                traceback.print_exc(file=sys.stderr)
                res = {"name": getattr(bench, "__name__", "?"), "error": str(err)}
            res.setdefault("area", area)
            res["bench_wall_time"] = time.perf_counter() - start
            results.append(res)
            if not args.json:
                _print(res)
    if args.json:
        print_json({"benchmarks": results})
    return 0


def _print(res: dict) -> None:
    w = sys.stdout.write
    head = f"[{res.get('area')}] {res.get('name', '?')}"
    if "error" in res:
        w(f"{head}: ERROR {res['error']}\n")
        return
    met = res.get("met")
    flag = "" if met is None else ("  (target met)" if met else "  (TARGET NOT MET)")
    w(f"{head}{flag}\n")
    if "target" in res:
        w(f"    target: {res['target']}\n")
    for key, val in res.items():
        if key in ("area", "name", "target", "met"):
            continue
        w(f"    {key}: {fmt(val) if isinstance(val, float | int | bool) else val}\n")
