#!/usr/bin/env bash
# Build a throwaway venv with the real ROS 2 Jazzy command-line tools beside the project's ROS
# wheels: launch/launch_ros (`ros2 launch`-equivalent LaunchService, test/dds/test_launch_real.py)
# and, when given, ros2cli (`ros2 param`, `ros2 topic`, `ros2 node`, `ros2 service`, `ros2 run`,
# ...). PyPI has none of them and this script downloads no sources: pass the folders of their
# jazzy source trees (clone them wherever you like):
#   https://github.com/ros2/launch              tag 3.4.3   (jazzy)
#   https://github.com/ros2/launch_ros          tag 0.26.6  (jazzy)
#   https://github.com/ros2/ros2cli             tag 0.32.2  (jazzy)
#   https://github.com/ros2/rosidl_runtime_py   tag 0.13.1  (jazzy; ros2topic/ros2service need it)
# In a ROS 2 install all of them come with ROS; this is only for this PyPI-based workspace, and
# `lcsim param` / `lcsim echo` cover `ros2 param` / `ros2 topic echo` without any of it.
#
#   tools/ros-tools-venv.sh [--ros2cli DIR --rosidl-runtime-py DIR] [LAUNCH_SRC LAUNCH_ROS_SRC] [VENV]
#     (VENV: .cache/ros-tools; give the launch sources, ros2cli's, or both)
#   export LCSIM_ROS_TOOLS_PYTHON=$PWD/.cache/ros-tools/bin/python
#   python -m pytest test/dds/test_launch_real.py
#   .cache/ros-tools/bin/ros2 param set /pid p 5.0      (after: source setup.sh)
set -euo pipefail
usage="usage: $0 [--ros2cli DIR --rosidl-runtime-py DIR] [LAUNCH_SRC LAUNCH_ROS_SRC] [VENV]"
ros2cli_src="" rrp_src=""
while [ $# -gt 0 ]; do
  case "$1" in
    --ros2cli) ros2cli_src=${2:?$usage}; shift 2 ;;
    --rosidl-runtime-py) rrp_src=${2:?$usage}; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) echo "$0: unknown option $1; $usage" >&2; exit 2 ;;
    *) break ;;
  esac
done
launch_src="" launch_ros_src=""
if [ $# -ge 2 ]; then launch_src=$1; launch_ros_src=$2; shift 2; fi
root="$(cd "$(dirname "$0")/.." && pwd)"
venv=${1:-$root/.cache/ros-tools}
if [ -z "$launch_src" ] && [ -z "$ros2cli_src" ]; then echo "$usage" >&2; exit 2; fi
if [ -n "$ros2cli_src" ] && [ -z "$rrp_src" ]; then
  echo "$0: --ros2cli needs --rosidl-runtime-py DIR too (ros2topic and ros2service import it)" >&2
  exit 2
fi
for d in "$launch_src" "$launch_ros_src" "$ros2cli_src" "$rrp_src"; do
  if [ -n "$d" ] && [ ! -d "$d" ]; then echo "$0: not a folder: $d" >&2; exit 2; fi
done
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet -r "$root/requirements.txt"
site=$("$venv/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
if [ -n "$launch_src" ]; then
  "$venv/bin/pip" install --quiet --no-deps "$launch_src/launch" "$launch_ros_src/launch_ros" \
    osrf-pycommon importlib-metadata lark
  # launch_ros imports composition_interfaces at start-up and it has no wheel: a stand-in lets
  # it import (composable nodes then do not work; this project uses none).
  mkdir -p "$site/composition_interfaces/srv"
  echo '"""Stand-in: no wheel on PyPI; lets launch_ros import."""' > "$site/composition_interfaces/__init__.py"
  printf 'class LoadNode:\n    class Request:\n        pass\n\n\nclass UnloadNode:\n    pass\n\n\nclass ListNodes:\n    pass\n' \
    > "$site/composition_interfaces/srv/__init__.py"
  "$venv/bin/python" -c "import launch, launch_ros.actions"
fi
if [ -n "$ros2cli_src" ]; then
  # The CLI's own PyPI deps, then the packages from source (no deps: rclpy etc. are the wheels').
  "$venv/bin/pip" install --quiet argcomplete importlib-metadata packaging psutil catkin-pkg
  pkgs=(ros2cli ros2node ros2service ros2param ros2topic ros2pkg ros2run ros2interface)
  "$venv/bin/pip" install --quiet --no-deps "$rrp_src" "${pkgs[@]/#/$ros2cli_src/}"
  # ament index entries, so that `ros2 pkg list` shows them as a ROS install would
  idx="$venv/share/ament_index/resource_index/packages"
  mkdir -p "$idx"
  for p in rosidl_runtime_py "${pkgs[@]}"; do : > "$idx/$p"; done
  "$venv/bin/ros2" --help > /dev/null
  "$venv/bin/python" -c "import ros2param, ros2topic.api, rosidl_runtime_py"
fi
echo "ready: export LCSIM_ROS_TOOLS_PYTHON=$venv/bin/python${ros2cli_src:+; ros2: $venv/bin/ros2}"
