# Source this file (`source setup.sh`) from the repository root to get a shell in which `lcsim`,
# the node executables and the tests work: the venv, the colcon overlay in install/, the venv's own
# ament index (the PyPI wheels install it there) and repo-local ROS logs and caches.
_lcsim_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
mkdir -p "$_lcsim_root/log"
# shellcheck disable=SC1091
. "$_lcsim_root/.venv/bin/activate"
if [ -f "$_lcsim_root/install/setup.sh" ]; then
  COLCON_CURRENT_PREFIX="$_lcsim_root/install" . "$_lcsim_root/install/setup.sh"
fi
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV" ;;
esac
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_lcsim_root/log/ros}"
export ROS_HOME="${ROS_HOME:-$_lcsim_root/log/ros_home}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$_lcsim_root/.cache/numba}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export LCSIM_ROOT="$_lcsim_root"
unset _lcsim_root
case ":$PATH:" in
  *":$LCSIM_ROOT/bin:"*) ;;
  *) export PATH="$LCSIM_ROOT/bin:$PATH" ;;
esac
