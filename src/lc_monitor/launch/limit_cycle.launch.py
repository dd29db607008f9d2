"""Start the lock-step limit-cycle loop (plant, PID, monitor; optionally the recorder).

Same nodes and the same parameters file as ``lcsim run``, for real ROS 2 installs:

    ros2 launch lc_monitor limit_cycle.launch.py scenario:=paper
    ros2 launch lc_monitor limit_cycle.launch.py params_file:=/path/my.yaml record:=true bag:=bags/x

The plant owns ``/clock`` (lock-step) and starts at t = 0 once the PID and the monitor (and the
recorder) subscribe to ``joint_states``; everyone else runs on sim time. ``duration`` > 0 stops
the plant after that many simulated seconds (0 = run until Ctrl-C).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    scenario = LaunchConfiguration("scenario")
    params_file = LaunchConfiguration("params_file")
    record = LaunchConfiguration("record")
    duration = LaunchConfiguration("duration")
    default_params = PathJoinSubstitution(
        [FindPackageShare("lc_monitor"), "config", [scenario, ".yaml"]])
    # joint_states readers the plant waits for before t = 0: PID + monitor (+ recorder)
    subscribers = PythonExpression(["3 if '", record, "'.lower() == 'true' else 2"])
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="paper",
                              description="scenario in share/lc_monitor/config (without .yaml)"),
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 parameters file (plant/pid/monitor sections)"),
        DeclareLaunchArgument("duration", default_value="0.0",
                              description="simulated seconds to run; 0 = until stopped"),
        DeclareLaunchArgument("record", default_value="false",
                              description="also start the MCAP recorder"),
        DeclareLaunchArgument("bag", default_value="bags/limit_cycle",
                              description="bag folder for the recorder"),
        Node(package="friction_plant", executable="plant", name="plant", output="screen",
             parameters=[params_file, {"clock_mode": "lockstep", "use_sim_time": False,
                                       "end_time": duration,
                                       "wait_for_subscribers": subscribers}]),
        Node(package="pid_controller", executable="pid", name="pid", output="screen",
             parameters=[params_file, {"use_sim_time": True}]),
        Node(package="lc_monitor", executable="monitor", name="monitor", output="screen",
             parameters=[params_file, {"use_sim_time": True}]),
        Node(package="lc_monitor", executable="recorder", name="recorder", output="screen",
             condition=IfCondition(record),
             parameters=[{"output": LaunchConfiguration("bag"), "use_sim_time": True}]),
    ])
