"""A worker on another host: the sim and controller in one network namespace, the learner in another.

The two namespaces are joined by a veth pair and nothing else, so every message crosses it
as UDP; Fast DDS's shared-memory transport is off (FASTDDS_BUILTIN_TRANSPORTS=UDPv4), as it
would be between machines. Discovery is widened as the README's "Other machines" says. Needs
root (network namespaces); skipped otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from rosgraph import ros_env

from adroit_msgs_py import dds, names

ADROIT = Path(sys.prefix) / "bin" / "adroit"
SUBNET = "10.231.7"


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def can_make_namespaces() -> str | None:
    """Why network namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces (ip netns)"
    if shutil.which("ip") is None:
        return "needs iproute2's ip to create network namespaces"
    return None


@pytest.fixture
def two_hosts():
    """Two network namespaces, "worker" (10.231.7.1) and "learner" (10.231.7.2), joined by a veth
    pair with a multicast route (Fast DDS discovers by multicast); removed afterwards."""
    why = can_make_namespaces()
    if why:
        pytest.skip(why)
    tag = uuid.uuid4().hex[:6]
    hosts = {"worker": f"adroit_w_{tag}", "learner": f"adroit_l_{tag}"}
    links = {"worker": f"vaw{tag}", "learner": f"val{tag}"}
    try:
        for ns in hosts.values():
            ip("netns", "add", ns)
        ip("link", "add", links["worker"], "type", "veth", "peer", "name", links["learner"])
        for i, role in enumerate(("worker", "learner"), start=1):
            ns, link = hosts[role], links[role]
            ip("link", "set", link, "netns", ns)
            ip("-n", ns, "addr", "add", f"{SUBNET}.{i}/24", "dev", link)
            ip("-n", ns, "link", "set", link, "up")
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", link)
    except (subprocess.CalledProcessError, OSError) as exc:
        for ns in hosts.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        pytest.skip(f"cannot create network namespaces here: {exc}")
    yield hosts, links
    for ns in hosts.values():
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def host_env(domain_id: int) -> dict[str, str]:
    """What the README asks of every machine: the subnet range, one domain, UDP only."""
    env = ros_env(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env.pop(dds.PROFILES_FILE_VAR, None)
    return env


def in_namespace(ns: str, cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, *cmd], env=env, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def link_bytes(ns: str, link: str) -> int:
    out = subprocess.run(["ip", "-n", ns, "-s", "-j", "link", "show", link], check=True, capture_output=True,
                         text=True).stdout
    return int(json.loads(out)[0]["stats64"]["rx"]["bytes"])


def shm_segments() -> set[str]:
    return {p.name for p in Path("/dev/shm").glob("fastrtps_*")} if Path("/dev/shm").is_dir() else set()


@pytest.mark.graph
@pytest.mark.slow
def test_a_learner_in_another_network_namespace_learns_from_a_worker_over_udp(tmp_path, domain_id, two_hosts):
    from adroit_learner_node.launcher import executable_path, ros_arg_value
    from adroit_learner_node.learn import sim_node_parameters
    from adroit_learner_node.tasks.positioning import positioning

    hosts, links = two_hosts
    env = host_env(domain_id)
    task = positioning()
    shm_before = shm_segments()
    workers = []
    try:
        sim = [str(executable_path("adroit_sim_node", "sim")), "--ros-args", "-r", "__ns:=/adroit"]
        for name, value in sim_node_parameters(task.sim).items():
            sim += ["-p", f"{name}:={ros_arg_value(value)}"]
        policy = [str(executable_path("adroit_policy_node", "policy")), "--ros-args", "-r", "__ns:=/adroit",
                  "-p", f"{names.PARAM_TIMING}:={names.TIMING_LOCKSTEP}",
                  "-p", f"{names.PARAM_STATE_LAYOUT}:={task.layout.name}"]
        workers = [in_namespace(hosts["worker"], sim, env, tmp_path / "sim.log"),
                   in_namespace(hosts["worker"], policy, env, tmp_path / "policy.log")]
        out = tmp_path / "run"
        learner = in_namespace(hosts["learner"], [sys.executable, str(ADROIT), "learn", "positioning", "--attach",
                                                  "--namespaces", "/adroit", "--iterations", "1", "--samples", "2",
                                                  "--out", str(out), "--no-video"], env, tmp_path / "learn.log")
        assert learner.wait(timeout=300) == 0, (tmp_path / "learn.log").read_text()[-3000:]
        rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
        assert [r["iteration"] for r in rows] == [0]
        # Two 2.5 s episodes of 24-joint, 40-cylinder frames at 20 Hz crossed the link, as UDP.
        assert link_bytes(hosts["learner"], links["learner"]) > 100_000
        assert link_bytes(hosts["worker"], links["worker"]) > 100_000
        assert shm_segments() - shm_before == set()  # no shared-memory segment was opened
    finally:
        for proc in workers:
            if proc.poll() is None:
                os.killpg(proc.pid, 2)
        for proc in workers:
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, 9)
