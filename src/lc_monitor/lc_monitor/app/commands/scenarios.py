"""``lcsim scenarios``: the shipped scenario files, with what each one is."""

from __future__ import annotations

import argparse
from typing import Any

from lc_monitor.app.commands._common import print_json

NAME = "scenarios"
HELP = "list the shipped scenarios: name, kind, one-line description, file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim scenarios``."""
    parser.add_argument("--json", action="store_true", help="print one JSON list")


def describe(name: str) -> dict[str, Any]:
    """One shipped scenario: name, kind, joints, description, path (built and checked whole).

    A scenario that fails to load is listed with its error as the description, so a broken
    shipped file shows up here instead of hiding the others.
    """
    from lc_monitor.scenario import load_scenario_file, resolve_scenario_path

    path = resolve_scenario_path(name)
    try:
        sf = load_scenario_file(name)
    except ValueError as err:
        return {"name": name, "kind": "invalid", "joints": [], "description": str(err),
                "path": str(path)}
    first = sf.first
    if first.linear_plant is not None:
        kind = "textbook"  # G(s) + a describing-function element, no mass/PID loop
    elif sf.multi_joint:
        kind = f"{len(sf.joints)} joints"
    else:
        kind = "loop"
    cli = sf.sections.get("lcsim", {}).get("ros__parameters", {})
    return {"name": name, "kind": kind, "joints": list(sf.joints),
            "description": str(cli.get("description", "")), "path": str(path)}


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim scenarios``."""
    from lc_monitor.scenario import available_scenarios, config_dir

    rows = [describe(n) for n in available_scenarios()]
    if args.json:
        print_json(rows)
        return 0
    from rich.table import Table

    from lc_monitor.app.commands._common import console

    table = Table(title=f"shipped scenarios ({config_dir()})", title_justify="left")
    for col in ("name", "kind", "description", "path"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r["name"], r["kind"], r["description"], r["path"])
    console = console()
    console.print(table)
    console.print("use one: lcsim simulate --scenario NAME; your own copy: --scenario "
                  "PATH.yaml", highlight=False)
    return 0
