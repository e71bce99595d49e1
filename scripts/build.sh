#!/usr/bin/env bash
# colcon build of the package (messages + Python library + executables) into install/.
# Needs .venv (scripts/setup_env.sh). Extra arguments go to `colcon build`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
# tf2_msgs comes with a ROS install but not as a PyPI wheel: build the vendored TFMessage
# (ros_vendor/README.md) when no tf2_msgs is found.
bases=("$root")
if ! python -c 'import tf2_msgs.msg' 2>/dev/null || \
    [ -d "$root/install/tf2_msgs" ]; then
  bases+=("$root/ros_vendor/tf2_msgs")
fi
colcon --log-base "$root/log" build \
  --base-paths "${bases[@]}" --build-base "$root/build" --install-base "$root/install" \
  --event-handlers console_cohesion- summary- status- \
  --cmake-args -DPython3_EXECUTABLE="$VIRTUAL_ENV/bin/python" -DBUILD_TESTING=OFF \
  "$@"
