"""Start the lock-step limit-cycle loop (plant, PID, monitor; optionally the recorder).

The same nodes with the same parameters as ``lcsim run``, for real ROS 2 installs:

    ros2 launch lc_monitor limit_cycle.launch.py scenario:=paper duration:=200
    ros2 launch lc_monitor limit_cycle.launch.py params_file:=/path/my.yaml record:=true bag:=bags/x
    ros2 launch lc_monitor limit_cycle.launch.py scenario:=paper-lugre namespace:=/arm1
    ros2 launch lc_monitor limit_cycle.launch.py scenario:=arm duration:=40

A multi-joint scenario (``arm``: ``plant.joints``) starts the same nodes: one plant and one PID for
every joint. The plant owns ``/clock`` (lock-step) and starts at t = 0 once the PID and the monitor
(and the recorder) subscribe to ``joint_states``; everyone else runs on sim time. One lock-step
loop per ROS domain: a plant that sees another ``/clock`` publisher stops (exit 2), so two loops
(``namespace:=/arm1``, ``namespace:=/arm2``) need two ``ROS_DOMAIN_ID``s. ``duration`` > 0 ends the
launch after that many simulated seconds (0 = run until Ctrl-C). What is started is decided by
:func:`lc_monitor.app.launch_spec.loop_node_specs` (tested without ROS); this file only turns its
specs into actions. Scenarios that are not a mass + PID loop are refused.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
    TimerAction,
)
from launch.event_handlers import OnProcessIO
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from lc_monitor.app.launch_spec import loop_node_specs

# Seconds between the plant's last sample and the end of the launch: the monitor publishes its
# final status and the recorder writes what is still in flight.
DRAIN = 2.0


def _loop(context):
    scenario = LaunchConfiguration("scenario").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context) or str(
        Path(FindPackageShare("lc_monitor").perform(context)) / "config" / f"{scenario}.yaml")
    record = LaunchConfiguration("record").perform(context).strip().lower() in ("true", "1")
    specs = loop_node_specs(params_file,
                            duration=float(LaunchConfiguration("duration").perform(context)),
                            record=record, bag=LaunchConfiguration("bag").perform(context))
    namespace = LaunchConfiguration("namespace").perform(context)
    nodes = {s.name: Node(package=s.package, executable=s.executable, name=s.name,
                          namespace=namespace, output="screen", parameters=[s.parameters])
             for s in specs}

    def on_plant_output(event):
        if b"end_time" in event.text and b"reached" in event.text:
            return [TimerAction(period=DRAIN, actions=[
                EmitEvent(event=Shutdown(reason="the run reached its duration"))])]
        return None

    ended = RegisterEventHandler(OnProcessIO(target_action=nodes["plant"],
                                             on_stdout=on_plant_output,
                                             on_stderr=on_plant_output))
    return [*nodes.values(), ended]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="paper",
                              description="scenario in share/lc_monitor/config (without .yaml)"),
        DeclareLaunchArgument("params_file", default_value="",
                              description="a scenario file instead of a shipped scenario"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the loop's nodes (e.g. /arm1)"),
        DeclareLaunchArgument("duration", default_value="0.0",
                              description="simulated seconds to run; 0 = until stopped"),
        DeclareLaunchArgument("record", default_value="false",
                              description="also start the MCAP recorder"),
        DeclareLaunchArgument("bag", default_value="bags/limit_cycle",
                              description="bag folder for the recorder"),
        OpaqueFunction(function=_loop),
    ])
