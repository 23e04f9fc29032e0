"""The graph is exposed on this host only unless the user widens discovery, checked on a node's own sockets."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from rosgraph import wait_for
from adroit_msgs_py import dds

VENV = Path(sys.prefix)
TELEOP = VENV / "lib" / "adroit_policy_node" / "teleop"
LOOPBACK = "127.0.0.1"


def bound_addresses(pid: int) -> list[tuple[str, str, int]]:
    """(protocol, address, port) of every IP socket process `pid` holds, from /proc."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    found = []
    for proto, family in (("udp", socket.AF_INET), ("tcp", socket.AF_INET), ("udp6", socket.AF_INET6),
                          ("tcp6", socket.AF_INET6)):
        for line in Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            address, port = fields[1].split(":")
            raw = bytes.fromhex(address)
            # /proc prints each 32-bit word in host (little-endian) order.
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            found.append((proto, socket.inet_ntop(family, raw), int(port, 16)))
    return found


def bare_env(domain_id: int, **extra: str) -> dict[str, str]:
    """A shell that never sourced env.sh: no venv on PATH, no ament index, no ROS settings."""
    return {"HOME": os.environ.get("HOME", "/tmp"), "PATH": "/usr/bin:/bin", "ROS_DOMAIN_ID": str(domain_id),
            "PYTHONUNBUFFERED": "1", **extra}


NODE_NAME = f"exposure_teleop_{os.getpid()}"
"""Unique on the host, so that no other test's teleop in the same domain passes for ours."""


def start(env: dict[str, str]) -> subprocess.Popen:
    """The teleop node (the quickest to start) as `ros2 run` starts it, in /adroit."""
    return subprocess.Popen([str(TELEOP), "--ros-args", "-r", "__ns:=/adroit", "-r", f"__node:={NODE_NAME}"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stop(proc: subprocess.Popen) -> str:
    """SIGINT to the node alone: a group-wide one could catch the short-lived Python child that
    glfw (imported by MuJoCo) starts to probe its library, and print that child's traceback."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.communicate(timeout=10)[0]


@pytest.mark.graph
@pytest.mark.parametrize("widen", [None, "SUBNET"], ids=["default", "subnet"])
def test_node_binds_loopback_only_unless_widened(ros_node, domain_id, widen):
    """The executable, run without env.sh and without the venv on PATH, binds 127.0.0.1 only and is
    still discovered from this host; ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET is what widens it."""
    extra = {dds.RANGE_VAR: widen} if widen else {}
    proc = start(bare_env(domain_id, **extra))
    try:
        def discovered() -> bool:
            assert proc.poll() is None, "teleop exited (did it run with the venv's Python?)"
            return (NODE_NAME, "/adroit") in ros_node.node.get_node_names_and_namespaces()

        assert wait_for(discovered, timeout=20), "teleop not discovered from this host"
        sockets = bound_addresses(proc.pid)
        assert any(proto == "udp" for proto, _, _ in sockets), sockets
        exposed = [s for s in sockets if s[1] != LOOPBACK]
        if widen:
            assert exposed, f"SUBNET should open sockets beyond loopback: {sockets}"
        else:
            assert not exposed, f"sockets beyond loopback: {exposed}"
    finally:
        out = stop(proc)
    assert "Traceback" not in out, out


def test_exposure_environment_keeps_only_the_users_widening():
    profile = str(dds.PROFILE)
    assert dds.PROFILE.is_file()
    for given in ({}, {dds.RANGE_VAR: "LOCALHOST"}, {dds.RANGE_VAR: "localhost", "ROS_LOCALHOST_ONLY": "1"}):
        env = dds.exposure_environment(given)
        assert env[dds.PROFILES_FILE_VAR] == profile and env[dds.RANGE_VAR] == "SYSTEM_DEFAULT", given
        assert "ROS_LOCALHOST_ONLY" not in env
    assert dds.exposure_environment({dds.RANGE_VAR: "OFF"})[dds.RANGE_VAR] == "OFF"
    for wide in ("SUBNET", "SYSTEM_DEFAULT"):
        given = {dds.RANGE_VAR: wide, dds.PROFILES_FILE_VAR: "/etc/mine.xml"}
        assert dds.exposure_environment(given) == given
    configured = dds.exposure_environment({})
    assert dds.exposure_environment(configured) == configured
    # A child given LOCALHOST again (a test harness does) stays loopback-only; SUBNET set later widens.
    assert dds.exposure_environment({**configured, dds.RANGE_VAR: "LOCALHOST"}) == configured
    widened = dds.exposure_environment({**configured, dds.RANGE_VAR: "SUBNET"})
    assert dds.PROFILES_FILE_VAR not in widened and widened[dds.RANGE_VAR] == "SUBNET"


def test_dds_security_request_is_refused_in_one_line(domain_id):
    result = subprocess.run([str(TELEOP)], env=bare_env(domain_id, ROS_SECURITY_ENABLE="true"),
                            capture_output=True, text=True, timeout=60)
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert result.returncode == dds.EXIT_REFUSED, lines
    assert len(lines) == 1 and "ROS_SECURITY_ENABLE" in lines[0], lines


def test_pinned_rmw_has_no_dds_security():
    """The evidence behind the refusal: if the wheels gain DDS Security, an opt-in secured mode is due."""
    library = (VENV / "lib" / "librmw_fastrtps_shared_cpp.so").read_bytes()
    assert b"This Fast DDS version doesn't have the security libraries" in library


def test_valve_publishers_warning_names_every_publisher(ros_node):
    import rclpy
    from std_msgs.msg import Float64MultiArray

    node = ros_node.node
    node.create_publisher(Float64MultiArray, "valve_commands", 1)
    assert wait_for(lambda: len(node.get_publishers_info_by_topic("valve_commands")) == 1, timeout=5)
    assert dds.valve_publishers_warning(node, "valve_commands") is None
    intruder = rclpy.create_node("intruder", namespace="/adroit", context=ros_node.context)
    try:
        intruder.create_publisher(Float64MultiArray, "/adroit/valve_commands", 1)
        assert wait_for(lambda: dds.valve_publishers_warning(node, "valve_commands") is not None, timeout=5)
        warning = dds.valve_publishers_warning(node, "valve_commands")
        assert "2 publishers on /adroit/valve_commands" in warning
        assert "/adroit/intruder" in warning and "/adroit/test_client" in warning
    finally:
        intruder.destroy_node()
