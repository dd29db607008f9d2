"""lcsim: friction-induced limit cycles in servo loops (the ``lc_monitor`` package).

Where things live (``docs/ARCHITECTURE.md`` lists every module):

* science, no rclpy: :mod:`~lc_monitor.scenario` (scenario files), :mod:`~lc_monitor.simulate`
  (the in-process loop), :mod:`~lc_monitor.measure` (cycle measurement),
  :mod:`~lc_monitor.hunting` (hunting or commanded motion, cycle by cycle), :mod:`~lc_monitor.loop`
  (the linear part G), :mod:`~lc_monitor.describing` (describing functions),
  :mod:`~lc_monitor.predict` (``1 + G N = 0``), :mod:`~lc_monitor.stickslip` (the stick-slip event
  map), :mod:`~lc_monitor.orbit` (exact periodic orbits), :mod:`~lc_monitor.paper_audit` (the
  reference paper's formulas, checked);
* :mod:`~lc_monitor.monitor`: the online monitor (core, node) and the offline analysis of bags;
* :mod:`~lc_monitor.recording`: the rosbag2-MCAP format, writer, reader, replay and recorder node;
* :mod:`~lc_monitor.app`: the ``lcsim`` command line, its sub-commands, the process launcher,
  reports and benchmarks.

The names below are imported lazily, so ``import lc_monitor`` costs nothing.
"""

from __future__ import annotations

from lc_monitor._lazy import lazy_exports

_EXPORTS = {
    "Scenario": "lc_monitor.scenario",
    "load_scenario": "lc_monitor.scenario",
    "simulate": "lc_monitor.simulate",
    "SimResult": "lc_monitor.simulate",
    "measure_limit_cycle": "lc_monitor.measure",
    "LimitCycleDetector": "lc_monitor.measure",
    "LimitCycleMeasurement": "lc_monitor.measure",
    "HuntingClassifier": "lc_monitor.hunting",
    "classify_stream": "lc_monitor.hunting",
    "numerical_df": "lc_monitor.describing",
    "predict_scenario": "lc_monitor.predict",
    "find_limit_cycles": "lc_monitor.predict",
    "stick_slip_cycle": "lc_monitor.stickslip",
    "find_orbit": "lc_monitor.orbit",
    "OrbitResult": "lc_monitor.orbit",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
