# Source this file (bash) to work with hmmapf_ros by hand:  source scripts/env.sh
# It activates .venv (scripts/setup_env.sh makes it), points the ament index at the ROS wheels,
# keeps DDS on loopback, keeps ROS logs inside the repository, and sources the colcon install
# (scripts/build.sh makes it) so `hmmapf_ros.msg` and the executables are found.
_hmmapf_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [[ ! -x "$_hmmapf_root/.venv/bin/python" ]]; then
  echo "env.sh: no .venv yet; run scripts/setup_env.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_hmmapf_root/.venv/bin/activate"
# The wheels find typesupports through the ament index, which lives in the venv's prefix.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_HOME="${ROS_HOME:-$_hmmapf_root/log/ros_home}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_hmmapf_root/log/ros}"
# Large images over best-effort QoS need a bigger shared-memory segment (docs/interfaces.md).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_hmmapf_root/config/fastdds_loopback.xml}"
if [[ -f "$_hmmapf_root/install/setup.bash" ]]; then
  # colcon's setup scripts read unset variables: allow that even under `set -u`.
  case $- in *u*) _hmmapf_nounset=1; set +u ;; *) _hmmapf_nounset=0 ;; esac
  # shellcheck disable=SC1091
  source "$_hmmapf_root/install/setup.bash"
  [[ $_hmmapf_nounset == 1 ]] && set -u
  unset _hmmapf_nounset
fi
unset _hmmapf_root
