"""Benchmarks behind ``lcsim bench``: one module per area, each with ``BENCHMARKS``.

A benchmark is a callable returning a dict of measured numbers; by convention it carries ``name``,
``target`` (the goal in words), ``ratio`` or the headline value, and ``met`` (bool).
"""

from __future__ import annotations

__all__ = ["AREAS", "module_of"]

AREAS: tuple[str, ...] = ("plant", "measure", "df", "orbit", "continue", "ros", "record",
                          "identify", "map")


def module_of(area: str) -> str:
    """The module of an area (``continue`` is ``continuation``: a Python keyword)."""
    return f"lc_monitor.app.bench.{'continuation' if area == 'continue' else area}"
