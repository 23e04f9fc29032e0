"""A fake hand on UDP: the process a real hand's firmware would be.

It owns a hand (the mock physics of `adroit_sim_node.mock_driver`, stepped to the wall
clock), applies the valve-command packets it receives, and sends a sensor packet at
`rate` Hz, stamped with ``time.time_ns()`` at measurement, to the sender of the newest
hello or command (`udp_hand.protocol`).
Like real hardware it cannot reset itself (a person puts it back) and it measures
only joint positions and velocities and chamber pressures: no touch, joint effort or
pressure-rate sensors, no motion capture. Its own watchdog vents every valve (u = -1)
when no command comes for `watchdog_s`; the next command resumes control.

    udp-hand-hardware [--host H] [--port P] [--rate HZ] [--scene S] [--watchdog-s S]

SIGINT / SIGTERM: exit 0.
"""

from __future__ import annotations

import argparse
import math
import select
import signal
import socket
import sys
import threading
import time

import numpy as np

from adroit_msgs_py.layout import N_CYLINDERS
from adroit_msgs_py.timing import PHYSICS_STEP_S
from adroit_sim_node import scenes
from adroit_sim_node.driver import DriverConfig
from adroit_sim_node.mock_driver import MockDriver
from udp_hand import protocol

MAX_CATCH_UP_S = 0.1
"""Most physics time stepped at once; a longer stall is skipped (and counted), not replayed."""


class FakeHand:
    """The hand and its UDP socket; `serve` runs it until stopped."""

    def __init__(self, endpoint: protocol.Endpoint, scene: str = scenes.POSITIONING, rate_hz: float = 100.0,
                 watchdog_s: float = 0.5):
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate: expected 1..1000 Hz, got {rate_hz}")
        if not (math.isfinite(watchdog_s) and watchdog_s > 0.0):
            raise ValueError(f"watchdog: expected a positive time, s, got {watchdog_s}")
        self.endpoint, self.period_s, self.watchdog_s = endpoint, 1.0 / rate_hz, watchdog_s
        self.hand = MockDriver()
        self.hand.configure(DriverConfig(scene=scenes.scene_config(scene)))
        self.hand.activate()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((endpoint.host, endpoint.port))
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot listen on udp {endpoint.host}:{endpoint.port}: {exc}") from exc
        self.sock.setblocking(False)
        self.counts = dict(sent=0, commands=0, rejected=0, skipped_s=0.0, vents=0)
        self.client: tuple[str, int] | None = None
        """Where sensor packets go: the sender of the newest hello or command."""
        self.command_seq = 0
        self.vented = False
        self._t0 = time.monotonic()
        self._stepped = 0
        self._last_command = self._t0

    def advance(self, now: float) -> None:
        """Step the physics to the monotonic time `now`."""
        due = int((now - self._t0) / PHYSICS_STEP_S) - self._stepped
        most = int(MAX_CATCH_UP_S / PHYSICS_STEP_S)
        if due > most:
            self.counts["skipped_s"] += (due - most) * PHYSICS_STEP_S
            self._stepped += due - most
            due = most
        if due > 0:
            self.hand.step(due)
            self._stepped += due

    def receive(self, now: float) -> None:
        """Apply every command packet waiting, in arrival order; note who sent the newest."""
        while True:
            try:
                data, sender = self.sock.recvfrom(protocol.COMMAND.size + 1)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            try:
                seq, u = protocol.decode_request(data)
                if u is None:  # a hello
                    self._take_client(sender)
                    continue
                self.advance(now)
                self.hand.write(u)  # ValueError for NaN; values outside [-1, 1] are clipped
            except ValueError as exc:
                self.counts["rejected"] += 1
                if self.counts["rejected"] == 1 or self.counts["rejected"] % 100 == 0:
                    print(f"udp-hand-hardware: rejected a command ({exc}); {self.counts['rejected']} so far",
                          flush=True)
                continue
            self._take_client(sender)
            self.counts["commands"] += 1
            self.command_seq = seq
            self._last_command = now
            if self.vented:
                self.vented = False
                print("udp-hand-hardware: commands again, valves under control", flush=True)

    def _take_client(self, sender: tuple[str, int]) -> None:
        if sender != self.client:
            self.client = sender
            print(f"udp-hand-hardware: sensor packets now go to udp {sender[0]}:{sender[1]}", flush=True)

    def tick(self, now: float) -> None:
        """Watchdog, then one measurement, sent to the driver's port."""
        self.advance(now)
        if not self.vented and now - self._last_command > self.watchdog_s:
            self.hand.write(-np.ones(N_CYLINDERS))
            self.vented = True
            self.counts["vents"] += 1
            print(f"udp-hand-hardware: no command for {self.watchdog_s} s, valves vented", flush=True)
        r = self.hand.read()
        if self.client is None:
            return
        self.counts["sent"] += 1
        packet = protocol.encode_sensors(self.counts["sent"], time.time_ns(), self.command_seq, self.vented,
                                         r.q, r.qdot, r.pressure_kpa)
        try:
            self.sock.sendto(packet, self.client)
        except OSError:
            pass  # the driver is gone: the datagram is lost, as on a wire

    def serve(self, stop: threading.Event) -> None:
        """Receive commands and send measurements every period until `stop` is set."""
        next_send = time.monotonic()
        while not stop.is_set():
            wait = max(0.0, next_send - time.monotonic())
            ready, _, _ = select.select([self.sock], [], [], min(wait, 0.05))
            now = time.monotonic()
            if ready:
                self.receive(now)
            if now >= next_send:
                self.tick(now)
                next_send += self.period_s
                if next_send < now:  # fell behind by more than a period: do not burst
                    next_send = now + self.period_s

    def close(self) -> None:
        self.hand.deactivate()
        self.sock.close()


def build_parser() -> argparse.ArgumentParser:
    env = protocol.Endpoint.from_env()
    parser = argparse.ArgumentParser(prog="udp-hand-hardware", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default=env.host, help=f"address to listen on (default {env.host})")
    parser.add_argument("--port", type=int, default=env.port,
                        help=f"UDP port for hellos and valve commands (default {env.port})")
    parser.add_argument("--rate", type=float, default=100.0, help="sensor packets per second (default 100)")
    parser.add_argument("--scene", choices=scenes.SCENES, default=scenes.POSITIONING,
                        help="where the hand starts (its joints; the mock has no object)")
    parser.add_argument("--watchdog-s", type=float, default=0.5,
                        help="vent every valve after this long without a command, s (default 0.5)")
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except ValueError as exc:  # a bad UDP_HAND_* environment variable
        print(f"udp-hand-hardware: {exc}", file=sys.stderr)
        return 2
    endpoint = protocol.Endpoint(args.host, args.port)
    try:
        hand = FakeHand(endpoint, args.scene, args.rate, args.watchdog_s)
    except (OSError, ValueError) as exc:
        print(f"udp-hand-hardware: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"udp-hand-hardware: hand in scene {args.scene!r} on udp {endpoint.host}:{endpoint.port}, "
          f"sensor packets at {args.rate:g} Hz", flush=True)
    try:
        hand.serve(stop)
    finally:
        hand.close()
    c = hand.counts
    print(f"udp-hand-hardware: stopped; {c['sent']} sensor packets sent, {c['commands']} commands applied, "
          f"{c['rejected']} rejected, {c['vents']} watchdog vents, {c['skipped_s']:.3f} s of stalls skipped",
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
