"""The grid of ``lcsim map``: ``--vary KEY=LO:HI:N`` axes and each point's scenario overrides.

An axis key is any ``--set`` key (``pid.i``, ``friction.v_s``, ``pid.elbow.d``); ``friction.KEY``
is short for ``plant.friction.KEY``. A *ratio key* ``NUM/DEN`` (``friction.F_s/F_c``) varies the
ratio: the value ``q`` sets ``NUM = q * DEN`` with ``DEN`` the point's own value of the other key
(after ``--set`` and the plain axes; a bare ``DEN`` is a sibling of ``NUM``). So
``--vary friction.F_s/F_c=1:2:5`` keeps ``F_c`` and moves ``F_s`` from ``F_c`` to ``2 F_c``.

Example
-------
>>> ax = parse_axis("pid.i=0:12:4")
>>> ax.key, ax.values
('pid.i', (0.0, 4.0, 8.0, 12.0))
>>> parse_axis("friction.F_s/F_c=1,1.5").ratio
('plant.friction.F_s', 'plant.friction.F_c')
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lc_monitor.scenario import yaml_number

__all__ = ["MAX_POINTS", "Axis", "Grid", "GridPoint", "parse_axis", "yaml_number"]

MAX_POINTS = 1_000_000
"""Most points one map may have (the table and the heatmap arrays grow with it)."""


def _full_key(key: str) -> str:
    return "plant." + key if key.startswith("friction.") else key


@dataclass(frozen=True)
class Axis:
    """One varied key and its values (in the order given)."""

    key: str
    """The key as written in the table (``friction.`` expanded to ``plant.friction.``)."""
    values: tuple[float, ...]

    @property
    def ratio(self) -> tuple[str, str] | None:
        """``(numerator key, denominator key)`` of a ratio key, else None."""
        if "/" not in self.key:
            return None
        num, den = self.key.split("/", 1)
        if "." not in den:
            den = num.rsplit(".", 1)[0] + "." + den
        return num, _full_key(den)


def parse_axis(text: str) -> Axis:
    """Parse ``KEY=LO:HI:N`` (N values from LO to HI, both included) or ``KEY=V1,V2,...``.

    Raises
    ------
    ValueError
        One line naming the bad part: no ``=``, a bad number, N < 1, a non-finite value, a
        ratio key with more than one ``/``.
    """
    if "=" not in text:
        raise ValueError(f"--vary {text!r} must look like KEY=LO:HI:N or KEY=V1,V2,...")
    key, spec = (s.strip() for s in text.split("=", 1))
    parts = key.split(".")
    if len(parts) < 2 or not all(parts) or key.count("/") > 1 or key.endswith("/"):
        raise ValueError(f"--vary {text!r}: key {key!r} must look like SECTION.KEY "
                         "(or SECTION.NUM/DEN for a ratio)")
    bad_values = ValueError(f"--vary {text!r}: values must be LO:HI:N or V1,V2,... (numbers), "
                            f"got {spec!r}")
    if ":" in spec:
        fields = spec.split(":")
        if len(fields) != 3:
            raise bad_values
        n_txt = fields[2].strip()
        if not n_txt.isdigit() or int(n_txt) < 1:
            raise ValueError(f"--vary {text!r}: N must be an integer >= 1, got {n_txt!r}")
        try:
            lo, hi = float(fields[0]), float(fields[1])
        except ValueError:
            raise bad_values from None
        n = int(n_txt)
        values = tuple(float(v) for v in np.linspace(lo, hi, n)) if n > 1 else (lo,)
    else:
        try:
            values = tuple(float(v) for v in spec.split(","))
        except ValueError:
            raise bad_values from None
    bad = [v for v in values if not math.isfinite(v)]
    if bad:
        raise ValueError(f"--vary {text!r}: values must be finite, got {bad[0]!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"--vary {text!r}: values repeat")
    if "/" in key:
        num, den = key.split("/")
        return Axis(f"{_full_key(num)}/{den}", values)
    return Axis(_full_key(key), values)


@dataclass(frozen=True)
class GridPoint:
    """One point: its index on each axis, its values, and the overrides that make it."""

    index: tuple[int, ...]
    values: Mapping[str, float]
    overrides: tuple[str, ...]


def _lookup(sections: Mapping[str, Any], key: str) -> Any:
    """The value of ``SECTION.A.B`` in parameter sections (None when absent)."""
    sec, *path = key.split(".")
    node: Any = sections.get(sec, {}).get("ros__parameters", {})
    # ROS-flattened keys (``friction.F_c`` stored as one name) or nested maps
    for i in range(len(path)):
        joined = ".".join(path[i:])
        if isinstance(node, Mapping) and joined in node:
            return node[joined]
        if not isinstance(node, Mapping) or path[i] not in node:
            return None
        node = node[path[i]]
    return node


@dataclass(frozen=True)
class Grid:
    """One or two axes; points in row-major order (the last axis fastest)."""

    axes: tuple[Axis, ...]

    def __post_init__(self) -> None:
        if not 1 <= len(self.axes) <= 2:
            raise ValueError(f"a map varies one or two keys, got {len(self.axes)}")
        keys = [a.key for a in self.axes]
        if len(set(keys)) != len(keys):
            raise ValueError(f"--vary {keys[0]} is given twice")
        if self.size > MAX_POINTS:
            raise ValueError(f"the grid has {self.size} points (limit {MAX_POINTS})")

    @property
    def shape(self) -> tuple[int, ...]:
        """Values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        """Number of points."""
        return math.prod(self.shape)

    @property
    def keys(self) -> tuple[str, ...]:
        """The axis keys, in order."""
        return tuple(a.key for a in self.axes)

    def points(self) -> Iterator[tuple[tuple[int, ...], dict[str, float]]]:
        """``(index, {key: value})`` of every point, lazily (row-major)."""
        for index in itertools.product(*(range(n) for n in self.shape)):
            yield index, {a.key: a.values[i] for a, i in zip(self.axes, index, strict=True)}

    def overrides(self, values: Mapping[str, float], base: Sequence[str],
                  sections_after: Any) -> tuple[str, ...]:
        """The ``--set`` overrides of one point: ``base``, the plain axes, then the ratios.

        ``sections_after(overrides)`` returns the sections those overrides make; it is used to
        read a ratio's denominator.

        Raises
        ------
        ValueError
            A ratio whose denominator the scenario does not set, or is zero.
        """
        out = list(base)
        for ax in self.axes:
            if ax.ratio is None:
                out.append(f"{ax.key}={yaml_number(values[ax.key])}")
        ratios = [ax for ax in self.axes if ax.ratio is not None]
        if ratios:
            sections = sections_after(out)
            for ax in ratios:
                num, den = ax.ratio  # type: ignore[misc]
                d = _lookup(sections, den)
                if isinstance(d, bool) or not isinstance(d, int | float):
                    raise ValueError(f"--vary {ax.key}: the scenario sets no number {den} "
                                     f"(got {d!r}); give it with --set {den}=VALUE")
                out.append(f"{num}={yaml_number(values[ax.key] * float(d))}")
        return tuple(out)
