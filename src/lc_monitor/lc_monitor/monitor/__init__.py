"""The limit-cycle monitor: one core (no rclpy) fed online by the node and offline from bags.

* :mod:`~lc_monitor.monitor.core`: :class:`MonitorCore` (detector + current prediction), the
  status and its diagnostic key/values;
* :mod:`~lc_monitor.monitor.joint_models`: :class:`ModelBook`, each joint's loop model from a
  model file, our nodes and ros2_control controllers' gains (:func:`read_model_file`);
* :mod:`~lc_monitor.monitor.model_feed`: ``ModelFeed``, which feeds the book over ROS;
* :mod:`~lc_monitor.monitor.joints`: :class:`JointMonitors`, one core per joint fed from one
  decoded JointState per message, with the levels OK/WARN/ERROR/STALE and units per joint;
* :mod:`~lc_monitor.monitor.node`: the ``monitor`` ROS node (plumbing only);
* :mod:`~lc_monitor.monitor.offline`: :func:`analyze_joints` / :func:`analyze_bag`, the same
  container run over a recording.
"""

from __future__ import annotations

from lc_monitor._lazy import lazy_exports

_EXPORTS = {
    "MonitorCore": "lc_monitor.monitor.core",
    "MonitorStatus": "lc_monitor.monitor.core",
    "Prediction": "lc_monitor.monitor.core",
    "predict_sections": "lc_monitor.monitor.core",
    "status_key_values": "lc_monitor.monitor.core",
    "JointModel": "lc_monitor.monitor.joint_models",
    "ModelBook": "lc_monitor.monitor.joint_models",
    "read_model_file": "lc_monitor.monitor.joint_models",
    "JointMonitors": "lc_monitor.monitor.joints",
    "JointStatus": "lc_monitor.monitor.joints",
    "AnalysisResult": "lc_monitor.monitor.offline",
    "BagAnalysis": "lc_monitor.monitor.offline",
    "analyze_bag": "lc_monitor.monitor.offline",
    "analyze_joints": "lc_monitor.monitor.offline",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
