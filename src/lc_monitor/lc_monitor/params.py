"""ROS parameter names <-> nested maps, the closest names to a mistyped one, and plain JSON values
(light: imported by the monitor node, the scenarios, the maps and the CLI dispatcher)."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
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


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"did you mean X?"`` (or ``"X or Y"``) for the names of ``choices`` closest to ``word``;
    ``""`` when none is close.

    A choice ``word`` is a prefix of comes first (an abbreviation), then the same name with ``_``
    and ``-`` swapped, then :func:`difflib.get_close_matches` (ratio >= 0.6).

    Examples
    --------
    >>> did_you_mean("papper", ["paper", "paper-lugre", "arm"])
    'did you mean paper?'
    >>> did_you_mean("paper_lugre", ["paper", "paper-lugre"])
    'did you mean paper-lugre?'
    >>> did_you_mean("zzz", ["paper"])
    ''
    """
    names = [str(c) for c in choices]
    swapped = [c for c in names if c in (word.replace("_", "-"), word.replace("-", "_"))]
    prefixed = [c for c in names if len(word.lstrip("-")) >= 2 and c.startswith(word)]
    close = swapped or prefixed or difflib.get_close_matches(word, names, n=1, cutoff=0.6)
    return f"did you mean {' or '.join(close[:2])}?" if close else ""


def json_safe(obj: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars by Python ones, recursively (tuples
    become lists): what ``json.dumps(..., allow_nan=False)`` takes."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str | bytes):
        try:
            obj = obj.item()
        except (ValueError, TypeError):
            pass
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
