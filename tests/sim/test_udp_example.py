"""The example hardware driver (examples/udp_hand): the fake hand, its driver, the contract kit, a learning run.

The fake hand runs as its own process (`udp-hand-hardware`), as hardware firmware
would, on a free UDP port of 127.0.0.1 handed to both ends through ``UDP_HAND_PORT``.
The learning run (``-k attach``) is docs/drivers.md's walk-through: a realtime sim
node on the udp_hand driver, a policy node and ``adroit learn positioning --attach``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from adroit_msgs_py.layout import (
    ACTUATED_JOINTS,
    JOINT_NAMES,
    N_CYLINDERS,
    PAIR_FIRST_INDEX,
    PAIR_SECOND_INDEX,
)
from adroit_sim_node.driver import (
    STAMPS_SYSTEM,
    ConfigurationError,
    DriverConfig,
    UnsupportedOperation,
    check_reading,
    resolve_driver,
)
from rosgraph import ros_env, wait_for

from adroit_sim_node import scenes

pytestmark = pytest.mark.timeout(120)
BIN = Path(sys.prefix) / "bin"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Hand:
    """One `udp-hand-hardware` process on a free port; its output in a log file."""

    def __init__(self, *args: str):
        self.port = free_udp_port()
        fd, log = tempfile.mkstemp(prefix="udp-hand-", suffix=".log")
        os.close(fd)
        self.log_path = Path(log)
        with open(self.log_path, "w") as out:
            self.proc = subprocess.Popen([str(BIN / "udp-hand-hardware"), "--port", str(self.port), *args],
                                         stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        assert wait_for(lambda: "sensor packets at" in self.log() or self.proc.poll() is not None, 30), self.log()
        assert self.proc.poll() is None, self.log()

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> int:
        """SIGTERM; the exit status."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        sys.stdout.write(f"\n----- udp-hand-hardware log -----\n{self.log()[-3000:]}\n")
        return self.proc.returncode


@pytest.fixture(scope="module")
def hand():
    h = Hand()
    yield h
    assert h.stop() == 0


@pytest.fixture
def driver(hand, monkeypatch):
    """The udp_hand driver, configured against the module's hand and active."""
    monkeypatch.setenv("UDP_HAND_PORT", str(hand.port))
    d = resolve_driver("udp_hand")()
    d.configure(DriverConfig())
    d.activate()
    yield d
    d.deactivate()
    d.close()


# -- the protocol -------------------------------------------------------------------------------

def test_packets_round_trip_and_a_foreign_datagram_is_refused_by_what_is_wrong():
    from udp_hand import protocol

    q, qdot, p = np.arange(24.0), -np.arange(24.0), np.linspace(0, 500, N_CYLINDERS)
    data = protocol.encode_sensors(7, 1_700_000_000_123_456_789, 5, True, q, qdot, p)
    assert len(data) == protocol.SENSORS.size == 744
    packet = protocol.decode_sensors(data)
    assert (packet.seq, packet.stamp_ns, packet.command_seq, packet.vented) == (7, 1_700_000_000_123_456_789, 5, True)
    assert np.array_equal(packet.q, q) and np.array_equal(packet.qdot, qdot) and np.array_equal(packet.pressure_kpa, p)
    seq, u = protocol.decode_request(protocol.encode_command(3, np.full(N_CYLINDERS, 0.5)))
    assert seq == 3 and u.shape == (N_CYLINDERS,) and len(protocol.encode_command(3, u)) == 336
    assert protocol.decode_request(protocol.encode_hello(9)) == (9, None)
    for bad, why in ((b"XXXX" + data[4:], "magic"), (data[:4] + b"\x02\x00" + data[6:], "version"),
                     (data[:-8], "bytes"), (data[:8], "header")):
        with pytest.raises(protocol.PacketError, match=why):
            protocol.decode_sensors(bad)


# -- the driver against the fake hand --------------------------------------------------------------

def test_the_entry_point_names_a_hardware_driver_that_declares_no_reset_no_step_and_no_optional_sensor():
    from udp_hand.driver import UdpHandDriver

    assert resolve_driver("udp_hand") is UdpHandDriver
    caps = UdpHandDriver.capabilities()
    assert (caps.driver, caps.can_reset, caps.can_step, caps.measures, caps.stamps) == \
        ("udp_hand", False, False, frozenset(), STAMPS_SYSTEM)


def test_the_driver_reads_finite_readings_of_system_time_whose_stamps_advance(driver):
    first = driver.read()
    time.sleep(0.03)
    second = driver.read()
    for r in (first, second):
        check_reading(r, driver.capabilities(), has_object=False)
        assert r.joint_effort is None and r.pressure_rate_kpa_s is None and r.touch_n is None and r.markers is None
    assert second.stamp_ns > first.stamp_ns
    assert abs(time.time_ns() - second.stamp_ns) < 1_000_000_000  # system time, measured a moment ago
    # Tendon force is p * A of the configured pneumatics.
    area = DriverConfig().pneumatics.piston_area_m2()
    assert np.allclose(second.tendon_force_n, second.pressure_kpa * 1000.0 * area)


def test_a_read_never_waits_and_repeats_the_last_packet_until_a_new_one_comes(driver):
    started = time.perf_counter()
    readings = [driver.read() for _ in range(200)]
    assert (time.perf_counter() - started) / 200 < 0.005
    assert len({r.stamp_ns for r in readings}) < 200  # 100 Hz packets: most reads repeat one


def test_a_write_reaches_the_hand_and_moves_a_joint(driver):
    limits = scenes.joint_limits_array()
    q0 = driver.read().q
    actuated = [JOINT_NAMES.index(j) for j in ACTUATED_JOINTS]
    joint = max(actuated, key=lambda j: limits[j, 1] - q0[j])
    u = np.zeros(N_CYLINDERS)
    u[list(PAIR_SECOND_INDEX)], u[list(PAIR_FIRST_INDEX)] = 1.0, -1.0  # every pair's second drives it up

    def moved() -> bool:
        driver.write(u)
        return driver.read().q[joint] > q0[joint] + 0.05
    assert wait_for(moved, timeout=2.0, period=0.02), (JOINT_NAMES[joint], q0[joint], driver.read().q[joint])
    assert wait_for(lambda: driver.read() and driver.latest.command_seq == driver.sent, timeout=1.0)
    assert not driver.latest.vented


def test_the_hand_vents_without_commands_and_the_next_command_resumes(driver):
    driver.write(np.zeros(N_CYLINDERS))
    assert wait_for(lambda: driver.read() and driver.latest.vented, timeout=2.0)
    driver.write(np.zeros(N_CYLINDERS))
    assert wait_for(lambda: driver.read() and not driver.latest.vented, timeout=1.0)


def test_reset_step_and_run_time_changes_are_refused(driver):
    with pytest.raises(UnsupportedOperation, match="udp_hand"):
        driver.reset(scenes.InitialState())
    with pytest.raises(UnsupportedOperation, match="udp_hand"):
        driver.step(1)
    with pytest.raises(UnsupportedOperation, match="udp_hand"):
        driver.update(DriverConfig())


def test_configure_fails_with_a_configuration_error_when_no_hand_runs(monkeypatch):
    port = free_udp_port()
    monkeypatch.setenv("UDP_HAND_PORT", str(port))
    d = resolve_driver("udp_hand")()
    started = time.monotonic()
    with pytest.raises(ConfigurationError, match=f"no sensor packet .*127.0.0.1:{port}.*udp-hand-hardware"):
        d.configure(DriverConfig())
    assert time.monotonic() - started < 2.0


def test_a_bad_port_in_the_environment_is_a_configuration_error(monkeypatch):
    monkeypatch.setenv("UDP_HAND_PORT", "http")
    with pytest.raises(ConfigurationError, match="UDP_HAND_PORT"):
        resolve_driver("udp_hand")().configure(DriverConfig())


# -- end to end ------------------------------------------------------------------------------------

def test_adroit_driver_check_passes_the_udp_hand(hand):
    result = subprocess.run([str(BIN / "adroit"), "driver", "check", "udp_hand"], capture_output=True, text=True,
                            env={**os.environ, "UDP_HAND_PORT": str(hand.port)}, timeout=120, check=False)
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    lines = out.splitlines()
    assert any(line.startswith("PASS ") for line in lines), out
    assert not any(line.startswith("FAIL ") for line in lines), out
    assert any(line.startswith("SKIP ") and "reset" in line for line in lines), out  # it cannot reset


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_learning_attaches_to_a_realtime_sim_on_the_udp_hand(tmp_path, domain_id, launch, ros_node):
    """docs/drivers.md's walk-through: hand, sim (driver udp_hand), policy node, adroit learn --attach."""
    from std_srvs.srv import Trigger

    fresh = Hand()
    sim = None
    try:
        env = {"UDP_HAND_PORT": str(fresh.port)}
        sim = launch("adroit_sim_node", "sim", params={"driver": "udp_hand"}, env=env)
        launch("adroit_policy_node", "policy")
        # A hand that cannot reset is homed through its valves.
        answer = ros_node.call(Trigger, "/adroit/reset", timeout=60)
        assert answer.success, answer.message
        assert json.loads(answer.message)["method"] == "homing", answer.message
        out = tmp_path / "run"
        log = tmp_path / "learn.log"
        with open(log, "w") as learn_out:
            learn = subprocess.Popen([str(BIN / "adroit"), "learn", "positioning", "--attach", "--iterations", "2",
                                      "--samples", "2", "--no-video", "--out", str(out)],
                                     env=ros_env(domain_id, env), stdout=learn_out, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        try:
            code = learn.wait(timeout=540)
        except subprocess.TimeoutExpired:
            os.killpg(learn.pid, signal.SIGINT)
            learn.wait(20)
            raise AssertionError(f"adroit learn did not finish:\n{log.read_text()[-3000:]}") from None
        assert code == 0, log.read_text()[-3000:]
        rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
        assert [r["iteration"] for r in rows] == [0, 1]
        assert sim.alive(), sim.log()[-3000:]
    finally:
        if sim is not None:
            sim.stop()  # before the hand, whose silence the sim would report as a fault
        assert fresh.stop() == 0
