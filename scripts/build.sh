#!/usr/bin/env bash
# colcon build of the package (messages + Python library + executables) into install/.
# Needs .venv (scripts/setup_env.sh). Extra arguments go to `colcon build`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
colcon --log-base "$root/log" build \
  --base-paths "$root" --build-base "$root/build" --install-base "$root/install" \
  --event-handlers console_cohesion- summary- status- \
  --cmake-args -DPython3_EXECUTABLE="$VIRTUAL_ENV/bin/python" -DBUILD_TESTING=OFF \
  "$@"
