"""ROS parameter names <-> nested maps (light: imported by the monitor node and the scenarios)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

STRUCTURED_KEYS = ("linear_plant", "nonlinearity", "box")
"""Keys whose map values are one structured value, not a group of parameters."""


def flatten_params(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameter maps as ROS names: ``{"friction": {"F_s": 1}}`` -> ``{"friction.F_s": 1}``.

    ``linear_plant``, ``nonlinearity`` and ``box`` are structured values, kept whole; so is an
    empty map (a value, ``{}``, that the reader then refuses by name, not a vanishing key).
    """
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v and key not in STRUCTURED_KEYS:
            out.update(flatten_params(v, key + "."))
        else:
            out[key] = v
    return out


def nest_params(flat: Mapping[str, Any]) -> dict[str, Any]:
    """ROS names back to nested maps: ``{"friction.F_s": 1}`` -> ``{"friction": {"F_s": 1}}``."""
    out: dict[str, Any] = {}
    for key, val in flat.items():
        cur = out
        parts = str(key).split(".")
        for part in parts[:-1]:
            nxt = cur.get(part)
            if not isinstance(nxt, dict):
                nxt = cur[part] = {}
            cur = nxt
        cur[parts[-1]] = val
    return out
