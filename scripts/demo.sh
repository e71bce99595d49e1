#!/usr/bin/env bash
# The embedded demo from nothing: install the pinned environment, build with colcon, then run
# the tracker on the demo bag (rendered once from the shipped motion capture) over DDS on
# loopback, print a summary and write pictures into artifacts/demo/run/.
# Exits non-zero if any step fails; extra arguments go to the demo (scripts/demo.sh --help).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup_env.sh"
mkdir -p "$root/log"
echo "demo.sh: building (colcon, log in log/build.out)"
"$root/scripts/build.sh" > "$root/log/build.out" 2>&1 || { cat "$root/log/build.out"; exit 1; }
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
# -P: the colcon install (with the generated hmmapf_ros.msg) is the hmmapf_ros that runs.
exec python -P -m hmmapf_ros.cli.demo "$@"
