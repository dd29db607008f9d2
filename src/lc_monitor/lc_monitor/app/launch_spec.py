"""What ``limit_cycle.launch.py`` starts, as plain data (no launch, no rclpy).

The launch file translates these specs into ``launch_ros`` ``Node`` actions one to one; keeping the
decisions here means they are tested without a ROS install (``test/test_launch_spec.py``), and the
launch file itself is executed by ``test/dds/test_launch_real.py`` where ``launch``/``launch_ros``
are installed.

Each node gets its own section of the scenario as a parameter dictionary, not the file's path:
a parameters file keyed ``plant:`` matches only the node ``/plant``, so under a namespace the
nodes would silently start with their defaults; a dictionary applies to the node whatever its
namespace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lc_monitor.app.launcher import node_sections
from lc_monitor.scenario import ScenarioFile, load_scenario_file

__all__ = ["NodeSpec", "loop_node_specs", "loop_scenario_file"]


@dataclass(frozen=True)
class NodeSpec:
    """One node of the loop: ``ros2 run <package> <executable>``, named ``name``, with these
    ``parameters``."""

    package: str
    executable: str
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)


def loop_scenario_file(params_file: str | Path, overrides: tuple[str, ...] | list[str] = ()
                       ) -> ScenarioFile:
    """The scenario file of a mass + PID loop (one joint or several), checked for launching.

    Raises
    ------
    ValueError
        If the file is not a valid scenario, or describes no mass + PID loop (a textbook
        describing-function case, or no plant or pid section).
    """
    sf = load_scenario_file(str(params_file), overrides)
    if any(s.linear_plant is not None or s.nonlinearity is not None for s in sf.joints.values()):
        raise ValueError(
            f"scenario {sf.name!r} is a textbook describing-function case "
            "(lcsim.linear_plant/nonlinearity), not a mass + PID loop: there is nothing to "
            "launch; use `lcsim predict` for it")
    missing = [s for s in ("plant", "pid") if s not in sf.sections]
    if missing:
        raise ValueError(f"scenario {sf.name!r} has no {' or '.join(missing)} section: "
                         "not a mass + PID loop")
    return sf


def loop_node_specs(params_file: str | Path, *, duration: float = 0.0, record: bool = False,
                    bag: str = "bags/limit_cycle") -> list[NodeSpec]:
    """The plant, PID and monitor (and recorder) of the lock-step loop a scenario file describes.

    A multi-joint file (``plant.joints``) starts the same three nodes: one plant and one PID for
    every joint, and the monitor with its section as it is.

    Parameters
    ----------
    params_file : str or Path
        A scenario (ROS 2 parameters file with ``plant``, ``pid``, ``monitor`` sections).
    duration : float
        Simulated seconds until the plant stops stepping (its ``end_time``); 0 = until stopped.
    record : bool
        Also start the recorder, writing ``bag`` with the scenario text stored in it (so
        ``lcsim analyze`` of the bag rebuilds the loop model and compares offline with online).
    bag : str
        The recorder's bag folder.

    Returns
    -------
    list of NodeSpec

    Raises
    ------
    ValueError
        If the file is not a valid scenario, or describes no mass + PID loop (a textbook
        describing-function case), lacks a parameter the nodes require, or ``duration`` is
        negative or not finite.
    """
    duration = float(duration)
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f"duration must be a finite number >= 0, got duration={duration!r}")
    sf = loop_scenario_file(params_file)
    extra: dict[str, dict[str, Any]] = {}
    if record:
        extra["recorder"] = {"output": str(bag), "topics": [""], "use_sim_time": True,
                             "scenario_yaml": sf.to_yaml()}
    # the same per-node parameters as `lcsim run` (plant lock-step, followers on sim time)
    sections = node_sections(sf.sections, duration=duration or None,
                             subscribers=3 if record else 2, extra=extra)
    packages = {"plant": ("friction_plant", "plant"), "pid": ("lc_pid", "pid"),
                "monitor": ("lc_monitor", "monitor"), "recorder": ("lc_monitor", "recorder")}
    # launch_ros cannot type an empty list (it passes "()" and the launch fails); the nodes
    # declare every list parameter with an empty default, so leaving it out is the same value.
    specs = [NodeSpec(*packages[node], node, _without_empty_lists(params))
             for node, params in sections.items()]
    return specs


def _without_empty_lists(params: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, val in params.items():
        if isinstance(val, dict):
            out[key] = _without_empty_lists(val)
        elif not (isinstance(val, list | tuple) and not val):
            out[key] = val
    return out
