"""`UdpHandDriver`: the sim node's driver for a hand that talks UDP (`udp_hand.protocol`).

Select it with ``-p driver:=udp_hand`` (the entry point of this package). It is a
hardware driver: it cannot reset the hand or step time, it measures none of the
optional sensor groups, and its stamps are the hand's system time.

- ``configure`` opens a socket to the hand (``UDP_HAND_HOST``, ``UDP_HAND_PORT``),
  says hello and waits at most `CONNECT_TIMEOUT_S` for a sensor packet; without one
  it raises `ConfigurationError` saying where it looked.
- ``read`` drains the socket without blocking and returns the newest packet. With no
  new packet it returns the last one again: its stamp does not advance, and the node
  treats the reading as stale. After `HELLO_AFTER_S` of silence it says hello again
  (a restarted hand streams to nobody until someone does).
- ``write`` sends one command packet. The hand's own watchdog vents if they stop.
- ``deactivate`` sends a vent command (u = -1).

The hand has no load cells: the tendon force is the chamber pressure times the piston
area, p * A, with A from the configured pneumatics (`PneumaticsConfig.piston_area_m2`).
Pneumatics and noise cannot change at run time (the supply is the hand's, not ours), so
`update` is refused and the node refuses those parameters.
"""

from __future__ import annotations

import socket
import time

import numpy as np

from adroit_msgs_py.layout import N_CYLINDERS
from adroit_sim_node.driver import (
    STAMPS_SYSTEM,
    ConfigurationError,
    DriverConfig,
    DriverError,
    HandDriver,
    HandReading,
)
from adroit_sim_node.pneumatics import KPA
from udp_hand import protocol

CONNECT_TIMEOUT_S = 1.0
"""Longest ``configure`` waits for the hand's first sensor packet, s."""
HELLO_AFTER_S = 0.2
"""``read`` says hello again after this long without a new sensor packet, s."""


class UdpHandDriver(HandDriver):
    """A hand on UDP: no reset, no step, no optional sensors, system-time stamps."""

    name = "udp_hand"
    supports_reset = False
    supports_step = False
    measures = frozenset()
    stamps = STAMPS_SYSTEM

    def __init__(self) -> None:
        super().__init__()
        self._sock: socket.socket | None = None
        self._latest: protocol.SensorPacket | None = None
        self._latest_at = 0.0
        self._hello_at = 0.0
        self._seq = 0
        self._why = ""
        self.endpoint = protocol.Endpoint()
        self.counts = dict(received=0, lost=0, out_of_order=0, bad=0)
        """Sensor datagrams received, lost (gaps in seq), dropped as out of order, not packets."""

    # -- life cycle ----------------------------------------------------------
    def on_configure(self, config: DriverConfig) -> None:
        self.close()
        try:
            self.endpoint = protocol.Endpoint.from_env()
        except ValueError as exc:
            raise ConfigurationError(f"{self.name}: {exc}") from exc
        where = f"udp {self.endpoint.host}:{self.endpoint.port}"
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Connected: only the hand's datagrams arrive, and a closed port is reported.
            sock.connect((self.endpoint.host, self.endpoint.port))
        except OSError as exc:
            sock.close()
            raise ConfigurationError(f"{self.name}: cannot open {where}: {exc}") from exc
        sock.setblocking(False)
        self._sock, self._latest, self._seq, self._why = sock, None, 0, ""
        self.counts = dict(received=0, lost=0, out_of_order=0, bad=0)
        self._force_per_kpa = config.pneumatics.piston_area_m2() * KPA
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while self._latest is None and time.monotonic() < deadline:
            self._hello()
            self._drain(wait_s=min(0.1, max(0.0, deadline - time.monotonic())))
        if self._latest is None:
            self.close()
            why = f" ({self._why})" if self._why else ""
            raise ConfigurationError(f"{self.name}: no sensor packet from the hand at {where} within "
                                     f"{CONNECT_TIMEOUT_S:g} s{why}; is udp-hand-hardware running there "
                                     f"(UDP_HAND_HOST, UDP_HAND_PORT)?")

    def on_activate(self) -> None:
        self._drain()

    def on_deactivate(self) -> None:
        self.on_write(-np.ones(N_CYLINDERS))

    def close(self) -> None:
        """Release the socket (``configure`` opens it again)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- cyclic operations ---------------------------------------------------
    def on_read(self) -> HandReading:
        self._drain()
        now = time.monotonic()
        if now - self._latest_at > HELLO_AFTER_S and now - self._hello_at > HELLO_AFTER_S:
            self._hello()
        p = self._latest
        return HandReading(stamp_ns=p.stamp_ns, q=p.q, qdot=p.qdot, pressure_kpa=p.pressure_kpa,
                           tendon_force_n=p.pressure_kpa * self._force_per_kpa)

    def on_write(self, u: np.ndarray) -> None:
        self._send(protocol.encode_command(self._seq + 1, u))

    @property
    def latest(self) -> protocol.SensorPacket | None:
        """The newest sensor packet (its ``command_seq`` tells which command the hand applied)."""
        return self._latest

    @property
    def sent(self) -> int:
        """Packets sent to the hand (the seq of the last one)."""
        return self._seq

    # -- internals -----------------------------------------------------------
    def _send(self, packet: bytes) -> None:
        self._seq += 1
        try:
            self._sock.send(packet)
        except ConnectionRefusedError as exc:  # the hand's port is closed: it is not running
            raise DriverError(f"{self.name}: the hand at udp {self.endpoint.host}:{self.endpoint.port} "
                              f"refused a packet: {exc}") from exc
        except OSError as exc:
            raise DriverError(f"{self.name}: cannot send to the hand: {exc}") from exc

    def _hello(self) -> None:
        self._hello_at = time.monotonic()
        try:
            self._send(protocol.encode_hello(self._seq + 1))
        except DriverError as exc:
            self._why = str(exc.__cause__)

    def _drain(self, wait_s: float = 0.0) -> None:
        """Take every datagram waiting (after at most `wait_s` for the first); keep the newest packet."""
        if wait_s > 0.0:
            self._sock.settimeout(wait_s)
        try:
            while True:
                data = self._sock.recv(protocol.SENSORS.size + 1)
                self._sock.setblocking(False)
                self._take(data)
        except (BlockingIOError, InterruptedError, TimeoutError):
            pass
        except ConnectionRefusedError as exc:  # the ICMP answer to an earlier send
            self._why = f"the hand's port is closed: {exc}"
        finally:
            self._sock.setblocking(False)

    def _take(self, data: bytes) -> None:
        try:
            packet = protocol.decode_sensors(data)
        except protocol.PacketError as exc:
            self.counts["bad"] += 1
            self._why = f"not a sensor packet: {exc}"
            return
        self.counts["received"] += 1
        latest = self._latest
        # Newer: a higher seq, or a newer stamp (the hand restarted and counts from 1 again).
        if latest is not None and packet.seq <= latest.seq and packet.stamp_ns <= latest.stamp_ns:
            self.counts["out_of_order"] += 1
            return
        if latest is not None and packet.seq > latest.seq + 1:
            self.counts["lost"] += packet.seq - latest.seq - 1
        self._latest, self._latest_at = packet, time.monotonic()

    def __del__(self) -> None:
        self.close()
