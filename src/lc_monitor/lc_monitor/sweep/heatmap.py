"""The heatmap PNG of a map: amplitude where the loop hunts, the other statuses in flat colours,
and the hunting boundary drawn from the grid (the contour between hunting and settled cells).

``refined`` is the boundary located by continuation (``run_map(..., refine_boundary=True)``,
``map.json``'s ``continuation_boundary``): one marker per segment, its shape by kind (a fold, an
orbit lost, a turn at a stick transition, a loss of stability, a cross where the period was
still growing without bound); a ring on a grid point where a stable hunting cycle coexists with
the settled run from rest.

``overlay`` is the hook for boundaries computed elsewhere (fold points from ``lcsim continue``):
a sequence of ``(value, value)`` points (``(value,)`` on a 1-D map) drawn as a labelled line, or
a callable given the matplotlib ``Axes`` to draw whatever it likes. matplotlib is imported here,
lazily, inside :func:`plot_map`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from lc_monitor.sweep.grid import Grid
from lc_monitor.sweep.point import STATUSES

__all__ = ["Overlay", "plot_map"]

Overlay = Sequence[Sequence[float]] | Callable[[Any], None] | None
"""Extra boundary: points in axis values, or ``draw(ax)``."""

_REFINED = {  # kind: (marker, colour, legend)
    "fold": ("D", "#e6550d", "fold (continuation)"),
    "nonsmooth_turn": ("d", "#e6550d", "turn at a stick transition (continuation)"),
    "lost": ("v", "#756bb1", "orbit lost (continuation)"),
    "stability_loss": ("^", "#d62728", "stability lost (continuation)"),
    "persists": ("o", "#e6550d", "a stable cycle coexists (continuation)"),
    "period_diverges": ("X", "#636363", "period grows without bound (continuation)"),
}
_FLAT = {"settled": "#d9d9d9", "undecided": "#fdd49e", "diverged": "#000000", "error": "#e41a1c"}


def plot_map(
    path: str | os.PathLike[str],
    grid: Grid,
    status: np.ndarray,
    amplitude: np.ndarray,
    *,
    title: str = "",
    boundary: Sequence[Sequence[float]] = (),
    overlay: Overlay = None,
    overlay_label: str = "continuation",
    refined: Sequence[Mapping[str, Any]] = (),
    unit: str = "",
    axis_units: Sequence[str] = (),
) -> None:
    """Write the map's heatmap (2-D) or amplitude curve (1-D) as a PNG.

    Parameters
    ----------
    path : path
        The PNG file.
    grid : Grid
    status : ndarray of int
        Status codes (index into :data:`~lc_monitor.sweep.point.STATUSES`, -1 error), grid shape.
    amplitude : ndarray
        Cycle amplitude (NaN where none), grid shape.
    title : str
    boundary : sequence of points
        The grid's boundary points (:func:`lc_monitor.sweep.runner.grid_boundary`), drawn on a
        1-D map as vertical lines (a 2-D map draws its contour instead).
    overlay : sequence of points or callable, optional
        A boundary from elsewhere (see the module docstring).
    overlay_label : str
        Legend label of ``overlay`` points.
    refined : sequence of dict
        The boundary items located by continuation (see the module docstring).
    unit : str
        Position unit for the colour bar.
    axis_units : sequence of str
        The unit of each axis's key (:meth:`lc_monitor.units.Units.of_key`), for the labels.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(7.0, 5.0), dpi=110)
    try:
        present = sorted({STATUSES[c] if c >= 0 else "error" for c in status.ravel() if c != -2})
        handles = [Patch(color=_FLAT[s], label=s) for s in present if s in _FLAT]
        if len(grid.axes) == 1:
            x = np.asarray(grid.axes[0].values)
            hunt = status == STATUSES.index("hunting")
            ax.plot(x[hunt], amplitude[hunt], "o-", color="#3182bd", label="hunting: amplitude")
            for s in present:
                if s in _FLAT:
                    sel = np.array([(STATUSES[c] if c >= 0 else "error") == s for c in status])
                    ax.plot(x[sel], np.zeros(int(sel.sum())), "s", color=_FLAT[s],
                            markeredgecolor="k", label=s)
            for k, b in enumerate(boundary):
                ax.axvline(b[0], color="k", ls="--", label="grid boundary" if k == 0 else None)
            ax.set_xlabel(_axis_label(grid, 0, axis_units))
            ax.set_ylabel(f"amplitude (half peak-to-peak){f' [{unit}]' if unit else ''}")
            handles = []
        else:
            # the first --vary key is horizontal: arrays go (axis 1, axis 0) = (rows, columns)
            xv = np.asarray(grid.axes[0].values)
            yv = np.asarray(grid.axes[1].values)
            status, amplitude = status.T, amplitude.T
            flat_codes = (STATUSES.index("settled"), STATUSES.index("undecided"),
                          STATUSES.index("diverged"), -1)
            flat = np.full(status.shape, np.nan)
            for k, c in enumerate(flat_codes):
                flat[status == c] = k
            cmap = ListedColormap([_FLAT["settled"], _FLAT["undecided"], _FLAT["diverged"],
                                   _FLAT["error"]])
            ax.pcolormesh(_edges(xv), _edges(yv), flat, cmap=cmap, vmin=-0.5, vmax=3.5,
                          shading="flat")
            amp = np.where(status == STATUSES.index("hunting"), amplitude, np.nan)
            if np.isfinite(amp).any():
                mesh = ax.pcolormesh(_edges(xv), _edges(yv), amp, cmap="viridis",
                                     shading="flat")
                fig.colorbar(mesh, ax=ax,
                             label=f"hunting amplitude{f' [{unit}]' if unit else ''}")
            hunt = (status == STATUSES.index("hunting")).astype(float)
            # undecided points are no evidence either way: the contour skips them
            hunt[(status != STATUSES.index("hunting")) & (status != STATUSES.index("settled"))] \
                = np.nan
            if len(xv) > 1 and len(yv) > 1 and np.nanmin(hunt) < 0.5 < np.nanmax(hunt):
                ax.contour(xv, yv, np.ma.masked_invalid(hunt), levels=[0.5], colors="k",
                           linewidths=1.5)
                handles.append(plt.Line2D([], [], color="k", label="hunting boundary (grid)"))
            ax.set_xlabel(_axis_label(grid, 0, axis_units))
            ax.set_ylabel(_axis_label(grid, 1, axis_units))
        _draw_refined(ax, grid, refined, handles, plt)
        if overlay is not None:
            if callable(overlay):
                overlay(ax)
            else:
                pts = np.asarray(overlay, dtype=float)
                if pts.size and len(grid.axes) == 1:
                    for k, v in enumerate(pts[:, 0]):
                        ax.axvline(v, color="#e6550d", lw=2,
                                   label=overlay_label if k == 0 else None)
                elif pts.size:
                    ax.plot(pts[:, 0], pts[:, 1], "-", color="#e6550d", lw=2,
                            label=overlay_label)
                    handles.append(plt.Line2D([], [], color="#e6550d", lw=2,
                                              label=overlay_label))
        if handles:
            ax.legend(handles=handles, loc="best", fontsize=8)
        elif len(grid.axes) == 1:
            ax.legend(loc="best", fontsize=8)
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(os.fspath(path))
    finally:
        plt.close(fig)


def _refined_point(grid: Grid, item: Mapping[str, Any]) -> list[float] | None:
    """Where an item is drawn: its boundary point; for ``persists`` the neighbour it reached, for
    ``period_diverges`` where the continuation stopped."""
    if item.get("point") is not None:
        return [float(v) for v in item["point"]]
    at = {"persists": "to", "period_diverges": "reached"}.get(str(item.get("kind")))
    if at is None or item.get(at) is None:
        return None
    frm = item.get("from") or {}
    try:
        pt = [float(frm[a.key]) for a in grid.axes]
        pt[grid.keys.index(item["axis"])] = float(item[at])
    except (KeyError, ValueError, TypeError):
        return None
    return pt


def _draw_refined(ax: Any, grid: Grid, refined: Sequence[Mapping[str, Any]], handles: list[Any],
                  plt: Any) -> None:
    by_kind: dict[str, list[list[float]]] = {}
    for item in refined:
        pt = _refined_point(grid, item)
        if pt is not None and item.get("kind") in _REFINED:
            by_kind.setdefault(str(item["kind"]), []).append(pt)
    for kind, pts in by_kind.items():
        marker, colour, label = _REFINED[kind]
        arr = np.asarray(pts, dtype=float)
        hollow = kind == "persists"
        if len(grid.axes) == 1:
            for k, v in enumerate(arr[:, 0]):
                ax.axvline(v, color=colour, lw=1.5, ls=":" if hollow else "-",
                           label=label if k == 0 else None)
            continue
        ax.plot(arr[:, 0], arr[:, 1], marker, ls="none", ms=8 if hollow else 6,
                mfc="none" if hollow else colour, mec=colour if hollow else "k",
                mew=1.5 if hollow else 0.5)
        handles.append(plt.Line2D([], [], marker=marker, ls="none",
                                  mfc="none" if hollow else colour,
                                  mec=colour if hollow else "k", label=label))


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around the values (midpoints; half a step beyond the ends)."""
    if v.size == 1:
        half = 0.05 * abs(float(v[0])) or 0.5
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate(([v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]))


def _axis_label(grid: Grid, k: int, units: Sequence[str]) -> str:
    """``key [unit]`` of axis ``k`` (the key alone when no unit is given)."""
    key = grid.axes[k].key
    return f"{key} [{units[k]}]" if k < len(units) and units[k] else key
