"""Gain maps (``lcsim map``): a grid over one or two scenario keys, each point judged hunting,
settled, undecided or diverged, computed on a Dask distributed cluster (no rclpy).

* :mod:`~lc_monitor.sweep.grid`: ``--vary`` axes (ratio keys included) and each point's overrides;
* :mod:`~lc_monitor.sweep.point`: one point's verdict and numbers (orbit, stick-slip map or
  sampled simulation; "no hunting" only from a settled run);
* :mod:`~lc_monitor.sweep.runner`: the cluster, the per-point cache, the streamed table;
* :mod:`~lc_monitor.sweep.boundary`: the hunting boundary between grid points, by continuation;
* :mod:`~lc_monitor.sweep.heatmap`: the heatmap PNG with the hunting boundary (matplotlib lazily).
"""

from __future__ import annotations

from lc_monitor._lazy import lazy_exports

_EXPORTS = {
    "Axis": "lc_monitor.sweep.grid",
    "Grid": "lc_monitor.sweep.grid",
    "boundary_segments": "lc_monitor.sweep.boundary",
    "refine_segment": "lc_monitor.sweep.boundary",
    "parse_axis": "lc_monitor.sweep.grid",
    "METHODS": "lc_monitor.sweep.point",
    "MapSettings": "lc_monitor.sweep.point",
    "evaluate_point": "lc_monitor.sweep.point",
    "MapPlan": "lc_monitor.sweep.runner",
    "MapSummary": "lc_monitor.sweep.runner",
    "grid_boundary": "lc_monitor.sweep.runner",
    "open_client": "lc_monitor.sweep.runner",
    "run_map": "lc_monitor.sweep.runner",
    "plot_map": "lc_monitor.sweep.heatmap",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
