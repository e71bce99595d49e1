#!/usr/bin/env bash
# The whole test suite from nothing: install the pinned environment, build, run pytest.
# Exits non-zero on any failure; extra arguments go to pytest (e.g. -k camera).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup_env.sh"
mkdir -p "$root/log"
"$root/scripts/build.sh" > "$root/log/build.out" 2>&1 || { cat "$root/log/build.out"; exit 1; }
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
# -P: do not put the working directory first on sys.path, so the colcon install (with the
# generated hmmapf_ros.msg) is the hmmapf_ros under test, not the bare source tree.
exec python -P -m pytest "$@"
