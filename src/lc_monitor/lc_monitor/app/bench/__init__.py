"""Benchmarks behind ``lcsim bench``: one module per area, each with ``BENCHMARKS``.

A benchmark is a callable returning a dict of measured numbers; by convention it carries ``name``,
``target`` (the goal in words), ``ratio`` or the headline value, and ``met`` (bool).
"""

from __future__ import annotations

__all__ = ["AREAS"]

AREAS: tuple[str, ...] = ("plant", "measure", "df", "orbit", "ros", "record", "identify", "map")
