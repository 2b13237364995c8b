#!/usr/bin/env bash
# Source ROS 2, the venv and the workspace, then run the command (e.g. `ros2 run dexgrasp_... ...`).
set -e
source /opt/ros/jazzy/setup.bash
source /opt/dexgrasp-venv/bin/activate
source /dexgrasp/install/setup.bash
exec "$@"
