#!/usr/bin/env bash
# Build a throwaway venv with the real ROS 2 Jazzy launch tools beside the project's ROS wheels,
# for checking what users of a real ROS install run (`ros2 launch`-equivalent LaunchService).
# PyPI has no launch/launch_ros: pass the folders of their jazzy source trees
# (ros2/launch at tag 3.4.3, ros2/launch_ros at tag 0.26.6).
#
#   tools/ros-tools-venv.sh /path/to/launch /path/to/launch_ros [VENV]   (VENV: .cache/ros-tools)
#   export LCSIM_ROS_TOOLS_PYTHON=$PWD/.cache/ros-tools/bin/python
#   python -m pytest test/dds/test_launch_real.py
set -euo pipefail
launch_src=${1:?usage: $0 LAUNCH_SRC LAUNCH_ROS_SRC [VENV]}
launch_ros_src=${2:?usage: $0 LAUNCH_SRC LAUNCH_ROS_SRC [VENV]}
root="$(cd "$(dirname "$0")/.." && pwd)"
venv=${3:-$root/.cache/ros-tools}
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet -r "$root/requirements.txt"
"$venv/bin/pip" install --quiet --no-deps "$launch_src/launch" "$launch_ros_src/launch_ros" \
  osrf-pycommon importlib-metadata lark
# launch_ros imports composition_interfaces at start-up and it has no wheel: a stand-in lets it
# import (composable nodes then do not work; this project uses none).
site=$("$venv/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
mkdir -p "$site/composition_interfaces/srv"
echo '"""Stand-in: no wheel on PyPI; lets launch_ros import."""' > "$site/composition_interfaces/__init__.py"
printf 'class LoadNode:\n    class Request:\n        pass\n\n\nclass UnloadNode:\n    pass\n\n\nclass ListNodes:\n    pass\n' \
  > "$site/composition_interfaces/srv/__init__.py"
"$venv/bin/python" -c "import launch, launch_ros.actions" && echo "ready: export LCSIM_ROS_TOOLS_PYTHON=$venv/bin/python"
