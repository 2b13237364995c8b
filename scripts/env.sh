# Source me: a shell with the workspace's Python, the ROS 2 variables and the built packages,
# the equivalent of `source /opt/ros/jazzy/setup.bash && source install/setup.bash` on a real install.
_dexgrasp_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
_dexgrasp_venv="$_dexgrasp_root/.venv"
if [ ! -x "$_dexgrasp_venv/bin/python" ]; then
  echo "dexgrasp: no venv at $_dexgrasp_venv; run scripts/bootstrap.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
export VIRTUAL_ENV="$_dexgrasp_venv"
case ":$PATH:" in *":$_dexgrasp_venv/bin:"*) ;; *) export PATH="$_dexgrasp_venv/bin:$PATH" ;; esac
# The ROS 2 wheels install an ament prefix into the venv itself.
export AMENT_PREFIX_PATH="$_dexgrasp_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_dexgrasp_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export ROS_DISTRO=jazzy
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export DEXGRASP_ASSETS="${DEXGRASP_ASSETS:-$(cd "$_dexgrasp_root/.." && pwd)/shared/assets}"
# Keep the torch/BLAS thread pools from fighting the DDS threads on small machines.
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-2}"
if [ "${1:-}" != "--no-install" ] && [ -f "$_dexgrasp_root/install/setup.sh" ]; then
  # colcon's setup.sh needs COLCON_CURRENT_PREFIX when sourced from elsewhere.
  COLCON_CURRENT_PREFIX="$_dexgrasp_root/install" . "$_dexgrasp_root/install/setup.sh"
fi
unset _dexgrasp_root _dexgrasp_venv
