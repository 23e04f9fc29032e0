"""How far the ADROIT graph is exposed: loopback-only by default, wider only when the user says so.

The pinned ROS wheels run Fast DDS 2.14.5 (ros-fastrtps). Left to its defaults it
listens on UDP on every interface and discovers over subnet multicast; rmw_fastrtps's
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` only narrows discovery: its own UDP
transport still binds 0.0.0.0 and an eth0 address. So every node executable calls
`limit_exposure` before rclpy starts, and the launcher of `adroit learn` starts
its nodes with `exposure_environment`: Fast DDS then loads the profile
`PROFILE` (sockets on 127.0.0.1 only, unicast discovery of this host's
participants, shared memory between processes), whether or not env.sh was
sourced. Nodes so configured still discover, and are discovered by, any ROS 2
process on this host and domain, whatever its discovery range.

The one way to widen it is the ROS setting itself:
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (or ``SYSTEM_DEFAULT``) set by the user;
the nodes then use Fast DDS's and rmw's own behavior (and a
FASTRTPS_DEFAULT_PROFILES_FILE of the user's, if any).

DDS Security (SROS2) is not available with these wheels: librmw_fastrtps_shared_cpp
is built without HAVE_SECURITY and libfastrtps without its security plugins
(PKI-DH, Access-Permissions, AES-GCM-GMAC), so rcl's ROS_SECURITY_* settings make
every node fail to start ("This Fast DDS version doesn't have the security
libraries"). `limit_exposure` refuses such a request in one line instead.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, MutableMapping
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_loopback.xml")
"""The Fast DDS XML profile of the default, loopback-only participant."""

PROFILES_FILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
"""The variable Fast DDS 2.x reads its default XML profile from (3.x renamed it FASTDDS_...)."""
RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
WIDE_RANGES = ("SUBNET", "SYSTEM_DEFAULT")
"""Discovery ranges that widen exposure beyond this host when the user sets them."""
SECURITY_VAR = "ROS_SECURITY_ENABLE"
EXIT_REFUSED = 2


def exposure_environment(environ: Mapping[str, str]) -> dict[str, str]:
    """`environ` with the loopback-only profile applied, unless the user widened discovery.

    Idempotent: SYSTEM_DEFAULT beside `PROFILE` is this function's own output, and
    stays loopback-only; SUBNET always widens (and drops `PROFILE` if an earlier
    configuration, env.sh's, set it).
    """
    env = dict(environ)
    ours = env.get(PROFILES_FILE_VAR) == str(PROFILE)
    requested = env.get(RANGE_VAR, "").strip().upper()
    if requested == "SUBNET" and ours:
        del env[PROFILES_FILE_VAR]
        return env
    if requested in WIDE_RANGES and not ours:
        return env
    if not PROFILE.is_file():
        # Fail closed: without the profile Fast DDS would listen on every interface.
        raise FileNotFoundError(f"{PROFILE} is missing (the loopback-only Fast DDS profile); "
                                f"reinstall adroit_msgs_py, or set {RANGE_VAR}=SUBNET to widen on purpose")
    env[PROFILES_FILE_VAR] = str(PROFILE)
    # rmw_fastrtps's LOCALHOST range adds a UDP transport of its own on every interface
    # beside the profile's; SYSTEM_DEFAULT leaves the transports to the profile. OFF (no
    # discovery beyond the process) keeps the profile's transports too.
    env[RANGE_VAR] = "OFF" if requested == "OFF" else "SYSTEM_DEFAULT"
    # The deprecated switch would override the range with rmw's LOCALHOST mode (see above).
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def security_requested(environ: Mapping[str, str]) -> bool:
    """Whether rcl would try DDS Security (``ROS_SECURITY_ENABLE=true``)."""
    return environ.get(SECURITY_VAR, "").strip().lower() == "true"


def security_refusal() -> str:
    """The one line a node prints when DDS Security is asked for."""
    return (f"{SECURITY_VAR}=true: DDS Security (SROS2) is not available with the pinned ROS wheels "
            f"(Fast DDS 2.14.5 built without its security plugins); unset it")


def apply_exposure(environ: MutableMapping[str, str] = os.environ) -> None:
    """Make `environ` (this process's, by default) `exposure_environment(environ)`."""
    configured = exposure_environment(environ)
    for name in set(environ) - set(configured):
        del environ[name]
    environ.update(configured)


def limit_exposure(environ: MutableMapping[str, str] = os.environ) -> None:
    """In a node executable, before rclpy starts: `apply_exposure`.

    Exits with status 2 and one line when DDS Security is requested, since the
    node could only fail later with an rcl traceback.
    """
    if security_requested(environ):
        print(security_refusal(), file=sys.stderr, flush=True)
        raise SystemExit(EXIT_REFUSED)
    apply_exposure(environ)


def valve_publishers_warning(node, topic: str) -> str | None:
    """A warning when `topic` has more than one publisher in the graph, else None.

    Counts publisher endpoints, not node names: a second process reusing the
    controller's node name is counted too. For the sim's /diagnostics: valve
    commands are meant to come from one controller.
    """
    infos = node.get_publishers_info_by_topic(topic)
    if len(infos) <= 1:
        return None
    publishers = sorted(f"{info.node_namespace.rstrip('/')}/{info.node_name}" for info in infos)
    return (f"{len(infos)} publishers on {node.resolve_topic_name(topic)}: {', '.join(publishers)}; "
            f"the valves follow one controller")
