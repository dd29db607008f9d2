"""Recordings: rosbag2-layout MCAP bags, written and read without a ROS graph.

* :mod:`~lc_monitor.recording.format`: the names our bags add to rosbag2's layout;
* :mod:`~lc_monitor.recording.writer`: :class:`BagRecorder` (the recorder's core, no rclpy);
* :mod:`~lc_monitor.recording.reader`: :func:`open_bag` (folders or ``.mcap`` files, recovery);
* :mod:`~lc_monitor.recording.replay`: republishing a bag with a ``/clock``;
* :mod:`~lc_monitor.recording.node`: the ``recorder`` ROS node;
* :mod:`~lc_monitor.recording.synthetic`: bags of in-process runs (tests, benchmarks).
"""

from __future__ import annotations

from lc_monitor._lazy import lazy_exports

_EXPORTS = {
    "BagRecorder": "lc_monitor.recording.writer",
    "message_definition": "lc_monitor.recording.writer",
    "Bag": "lc_monitor.recording.reader",
    "BagError": "lc_monitor.recording.reader",
    "open_bag": "lc_monitor.recording.reader",
    "replay": "lc_monitor.recording.replay",
    "synthetic_bag": "lc_monitor.recording.synthetic",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
