# Source this file (`source env.sh`) to get the project's ROS 2 Jazzy environment in your shell:
# the venv with rclpy/Fast DDS, MuJoCo and torch, the ament index of our packages, and an
# isolated default ROS domain on this host only (Fast DDS bound to 127.0.0.1, as the node
# executables do without this file: adroit_msgs_py/dds.py). Set ROS_DOMAIN_ID or
# ROS_AUTOMATIC_DISCOVERY_RANGE before sourcing to choose others (SUBNET for workers on
# other machines: the one way to widen discovery).
_adroit_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -x "$_adroit_root/.venv/bin/python" ]; then
    echo "env.sh: $_adroit_root/.venv is missing; run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_adroit_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_adroit_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
case "${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}" in
    SUBNET)  # widened by the user, also after an earlier source of this file
        [ "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" != "$_adroit_root/src/adroit_msgs_py/adroit_msgs_py/fastdds_loopback.xml" ] ||
            unset FASTRTPS_DEFAULT_PROFILES_FILE
        ;;
    SYSTEM_DEFAULT) ;;  # the user's, or set by an earlier source of this file
    *)
        # rmw's own LOCALHOST range still binds every interface; the profile binds loopback only.
        export FASTRTPS_DEFAULT_PROFILES_FILE="$_adroit_root/src/adroit_msgs_py/adroit_msgs_py/fastdds_loopback.xml"
        [ "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" = OFF ] || export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
        unset ROS_LOCALHOST_ONLY
        ;;
esac
export MUJOCO_GL="${MUJOCO_GL:-egl}"
unset _adroit_root
