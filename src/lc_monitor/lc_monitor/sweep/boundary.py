"""The hunting boundary of a map located by continuation, between the grid's points.

The grid says only that the boundary lies between a hunting point and its settled (or diverged)
neighbour. Along every such pair of neighbours (a *segment*, on one axis) the hunting orbit is
continued (:func:`lc_monitor.continuation.continue_orbit`) from the hunting point towards the
other one, and the first place it ends is the boundary on that segment:

* ``fold``: the stable hunting cycle meets its unstable companion and both vanish (a
  saddle-node of cycles; the branch turns back, which a grid of runs from rest cannot see);
* ``lost``: the orbit is lost with a reason (a stick phase reaches the section, the period grows
  without bound, the orbit shrinks onto the equilibrium, ...);
* ``nonsmooth_turn``: the branch turns where the return map is not smooth (a stick phase
  appearing or vanishing: a grazing fold);
* ``stability_loss``: the orbit goes on but its largest Floquet multiplier leaves the unit
  circle (period doubling, Neimark-Sacker, or through +1 without a turn), interpolated on
  ``max |mu| = 1``;
* ``persists``: the orbit reaches the other point, stable there: that point's run from rest
  settled (or diverged) while a stable hunting cycle coexists with it (bistable; the grid's
  boundary there is the basin's, not the cycle's);
* ``period_diverges``: the period grows without bound towards the neighbour (past
  ``PERIOD_GROWTH`` times the hunting point's, e.g. like ``1/i`` towards ``i = 0``): the
  cycle sticks ever longer and ends at or next to the neighbour, not in a fold; where the
  continuation stopped is ``reached``;
* ``unresolved``: the continuation stopped first (its work budget, its point budget) or could
  not start; the reason says which.

Continuation follows the continuous-time closed loop (that of ``--method orbit``); with the
sampled methods the two can differ near the boundary (the 5 ms hold loses canudas1995's cycle
before the continuous loop's fold). A ratio axis (``friction.F_s/F_c``) is continued in its
numerator with the denominator held, and reported as a ratio.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from lc_monitor.scenario import Scenario
from lc_monitor.sweep.grid import Grid
from lc_monitor.sweep.point import STATUSES

__all__ = ["BOUNDARY_KINDS", "BOUNDARY_WORK", "Segment", "boundary_segments", "refine_segment"]

BOUNDARY_KINDS: tuple[str, ...] = ("fold", "lost", "nonsmooth_turn", "stability_loss",
                                   "persists", "period_diverges", "unresolved")
"""What a refined segment's ``kind`` can be (see the module docstring)."""

BOUNDARY_WORK = 5.0e7
"""Integrator substeps one segment may use (8-10 s of one core of the 2-core machine the project
is measured on); a fold one grid step away takes 1-3 s."""

PERIOD_GROWTH = 3.0
"""A period this many times the hunting point's is taken as growing without bound."""

_POINTS = 150  # branch points per segment at most (the work budget binds first on slow orbits)
_ENDS = ("fold", "nonsmooth_turn", "lost", "period_doubling", "neimark_sacker")


@dataclass(frozen=True)
class Segment:
    """Two neighbouring grid points on one axis, one hunting and the other not."""

    axis: int
    inside: tuple[int, ...]
    """Index of the hunting point (the continuation's start)."""
    outside: tuple[int, ...]
    """Index of the settled or diverged neighbour (its target)."""
    outside_status: str


def boundary_segments(grid: Grid, status: np.ndarray) -> list[Segment]:
    """Every pair of neighbours on an axis of which one hunts and the other settled or diverged.

    Undecided and failed points are no evidence, so they make no segment.
    """
    hunt = STATUSES.index("hunting")
    other = {STATUSES.index("settled"): "settled", STATUSES.index("diverged"): "diverged"}
    out: list[Segment] = []
    for idx in np.ndindex(*grid.shape):
        if status[idx] != hunt:
            continue
        for axis in range(len(grid.shape)):
            for step in (-1, 1):
                j = list(idx)
                j[axis] += step
                if not 0 <= j[axis] < grid.shape[axis]:
                    continue
                code = int(status[tuple(j)])
                if code in other:
                    out.append(Segment(axis, tuple(int(v) for v in idx), tuple(j), other[code]))
    return out


def refine_segment(scenario: Scenario, key: str, start: float, to: float, *,
                   beyond: float | None = None, ratio: bool = False,
                   max_work: float = BOUNDARY_WORK) -> dict[str, Any]:
    """Locate the hunting boundary between a hunting point and its neighbour by continuation.

    Parameters
    ----------
    scenario : Scenario
        The hunting point's loop.
    key : str
        The axis key (a ``--set`` key; for a ratio axis its numerator key).
    start, to : float
        The axis values at the hunting point and at the neighbour (ratios for a ratio axis).
    beyond : float, optional
        How far on to follow the orbit when it outlives the neighbour (default ``to``): the
        last of the non-hunting points in a row on that side, so a cycle that coexists with
        several of them is followed to where it really ends.
    ratio : bool
        The axis is a ratio ``NUM/DEN``: ``key`` is ``NUM``, continued with ``DEN`` held.
    max_work : float
        Integrator substeps at most.

    Returns
    -------
    dict
        ``kind`` (:data:`BOUNDARY_KINDS`), ``value`` (the boundary on the axis, None for
        ``persists``, ``period_diverges`` and ``unresolved``), ``reached`` (the last value the
        orbit was continued to), ``past_neighbour`` (the cycle outlives the
        neighbour: it coexists with what the run from rest reached there), ``description``, the
        ``amplitude`` and ``period`` of the orbit there (or at the last point reached),
        ``evaluations`` and ``wall_time``. A continuation that cannot start (no orbit at the
        hunting point, a bad key) is ``unresolved`` with the reason, not an exception.

    Raises
    ------
    ValueError
        ``beyond`` on the start's side of the neighbour.
    """
    from lc_monitor.continuation import ParameterFamily, continue_orbit

    t0 = time.perf_counter()
    far = to if beyond is None else float(beyond)
    if (far - start) * (to - start) <= 0 or abs(far - start) < abs(to - start):
        raise ValueError(f"beyond={far!r} must lie past the neighbour {to!r} seen from {start!r}")
    out: dict[str, Any] = {"kind": "unresolved", "value": None, "reached": None,
                           "past_neighbour": False,
                           "description": "", "amplitude": None, "period": None,
                           "evaluations": 0}
    try:
        scale = 1.0
        if ratio:
            if start == 0.0:
                raise ValueError(f"the ratio is 0 at the hunting point ({key})")
            scale = ParameterFamily(scenario, key).start / start  # the held denominator
        br = continue_orbit(scenario, key, far * scale, max_points=_POINTS, max_work=max_work,
                            stop_at=("fold", "nonsmooth_turn"),
                            max_period_factor=PERIOD_GROWTH)
    except ValueError as err:
        out["description"] = f"continuation could not start: {err}"
        out["wall_time"] = time.perf_counter() - t0
        return out
    out["evaluations"] = br.evaluations
    out["reached"] = br.points[-1].value / scale
    lo, hi = min(start, far), max(start, far)

    def inside(v: float) -> bool:
        return lo - 1e-9 * max(abs(lo), abs(hi), 1.0) <= v <= hi + 1e-9 * max(abs(hi), 1.0)

    slowing = next((b for b in br.bifurcations
                    if b.kind == "lost" and "period grows" in b.description), None)
    first = next((b for b in br.bifurcations if b.kind in _ENDS and b is not slowing
                  and inside(b.value / scale)), None)
    pts = br.points
    # stability lost on the way without a bifurcation found (e.g. a multiplier through +1)
    loss = None
    for a, b in itertools.pairwise(pts):
        if a.stable and not b.stable:
            fa, fb = a.max_abs_multiplier - 1.0, b.max_abs_multiplier - 1.0
            w = fa / (fa - fb) if fa != fb else 0.5
            loss = (a.value + w * (b.value - a.value), a, b)
            break
    # at a fold max |mu| reaches 1 too: the crossing at the fold's refined point is the fold
    if first is not None and (loss is None or _before(first.value, loss[0], br.start)
                              or loss[2].refined == "fold"
                              or abs(loss[0] - first.value) <= 1e-6 * max(1.0, abs(first.value))):
        kind = "stability_loss" if first.kind in ("period_doubling", "neimark_sacker") \
            else first.kind
        out.update(kind=kind, value=first.value / scale, amplitude=first.amplitude,
                   period=first.period, description=first.description)
    elif loss is not None and inside(loss[0] / scale):
        v, a, b = loss
        out.update(kind="stability_loss", value=v / scale, amplitude=a.amplitude,
                   period=a.period,
                   description=f"max |mu| crosses 1 between {key}={a.value:.6g} "
                   f"({a.max_abs_multiplier:.4g}) and {b.value:.6g} ({b.max_abs_multiplier:.4g})")
    elif slowing is not None:
        p0 = pts[0]
        out.update(kind="period_diverges", amplitude=slowing.amplitude, period=slowing.period,
                   description=f"the period grows without bound towards {key}={far * scale:.6g}"
                   f": {p0.period:.4g} s at {p0.value:.6g}, {slowing.period:.4g} s at "
                   f"{slowing.value:.6g}; the cycle sticks ever longer and ends at or next to "
                   "the neighbour, not in a fold")
    elif br.end == "reached" and pts[-1].stable:
        last = pts[-1]
        out.update(kind="persists", amplitude=last.amplitude, period=last.period,
                   past_neighbour=True,
                   description=f"the stable orbit continues to {key}={last.value:.6g} "
                   f"(amplitude {last.amplitude:.4g}, period {last.period:.4g} s): there a "
                   "hunting cycle coexists with what the run from rest reached")
    else:
        last = pts[-1]
        out.update(amplitude=last.amplitude, period=last.period,
                   description=f"not located: the continuation ended {br.end} at "
                   f"{key}={last.value:.6g} (period {last.period:.4g} s) before "
                   f"{key}={far * scale:.6g}: {br.end_reason}")
    if out["value"] is not None:
        out["past_neighbour"] = abs(out["value"] - start) > abs(to - start)
        if out["past_neighbour"]:
            out["description"] += (f" (past the neighbour at {to:.6g}: up to here a stable "
                                   "hunting cycle coexists with what the run from rest reached)")
    out["wall_time"] = time.perf_counter() - t0
    return out


def _before(a: float, b: float, start: float) -> bool:
    """``a`` is met before ``b`` going away from ``start``."""
    return abs(a - start) <= abs(b - start)

