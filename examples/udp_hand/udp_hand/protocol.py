"""The UDP hand's packets and addresses, shared by the hand (`hardware`) and its driver (`driver`).

Three datagram kinds, all little-endian, all starting with the same 16-byte header:

    header   magic  4s   b"ADRH"
             version u16  PROTOCOL_VERSION
             kind   u16   KIND_SENSORS, KIND_COMMAND or KIND_HELLO
             seq    u64   the sender's packet count, from 1

    hello    (driver -> hand, the header alone) "send your sensor packets to me"

    sensors  (hand -> driver, at the hand's rate, 744 bytes)
             stamp_ns    i64  time of measurement, ns since the epoch (time.time_ns())
             command_seq u64  seq of the last command the hand applied (0: none yet)
             flags       u32  FLAG_VENTED: the hand's watchdog vented the valves
             reserved    u32  0
             q           24 f64  joint positions, rad, JOINT_NAMES order
             qdot        24 f64  joint velocities, rad/s
             pressure    40 f64  chamber pressures, kPa gauge, CYLINDER_NAMES order

    command  (driver -> hand, 336 bytes)
             u           40 f64  valve commands in [-1, 1], CYLINDER_NAMES order

The hand listens on ``host:port`` and sends its sensor packets to the sender of the
newest hello or command it received: one driver at a time has the hand. Both ends
take the address from `Endpoint.from_env` (``UDP_HAND_HOST``, ``UDP_HAND_PORT``), so
one environment sets both.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

import numpy as np

from adroit_msgs_py.layout import N_CYLINDERS, N_JOINTS

MAGIC = b"ADRH"
PROTOCOL_VERSION = 1
KIND_SENSORS = 1
KIND_COMMAND = 2
KIND_HELLO = 3
FLAG_VENTED = 1

HEADER = struct.Struct("<4sHHQ")
SENSORS = struct.Struct(f"<4sHHQqQII{N_JOINTS}d{N_JOINTS}d{N_CYLINDERS}d")
COMMAND = struct.Struct(f"<4sHHQ{N_CYLINDERS}d")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 47310
ENV_HOST = "UDP_HAND_HOST"
ENV_PORT = "UDP_HAND_PORT"


class PacketError(ValueError):
    """A datagram that is not a packet of this protocol (size, magic, version or kind)."""


@dataclass(frozen=True)
class Endpoint:
    """Where the hand listens.

    Attributes:
        host: the hand's IPv4 address (127.0.0.1: this machine only).
        port: the hand's UDP port, for hellos and valve commands.
    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> Endpoint:
        """The endpoint of ``UDP_HAND_*`` environment variables; the defaults for those unset.

        Raises:
            ValueError: a port that is not an integer in 1..65535.
        """
        env = os.environ if env is None else env
        return cls(host=env.get(ENV_HOST, DEFAULT_HOST), port=_port(env, ENV_PORT, DEFAULT_PORT))


def _port(env, name: str, default: int) -> int:
    text = env.get(name)
    if text is None:
        return default
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise ValueError(f"{name}: expected a port in 1..65535, got {text!r}")
    return port


@dataclass(frozen=True)
class SensorPacket:
    """One decoded sensor packet (see the module docstring for units and orders)."""

    seq: int
    stamp_ns: int
    command_seq: int
    vented: bool
    q: np.ndarray
    qdot: np.ndarray
    pressure_kpa: np.ndarray


def encode_sensors(seq: int, stamp_ns: int, command_seq: int, vented: bool, q: np.ndarray,
                   qdot: np.ndarray, pressure_kpa: np.ndarray) -> bytes:
    """The bytes of a sensor packet."""
    return SENSORS.pack(MAGIC, PROTOCOL_VERSION, KIND_SENSORS, seq, stamp_ns, command_seq,
                        FLAG_VENTED if vented else 0, 0, *q, *qdot, *pressure_kpa)


def encode_hello(seq: int) -> bytes:
    """The bytes of a hello packet."""
    return HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_HELLO, seq)


def encode_command(seq: int, u: np.ndarray) -> bytes:
    """The bytes of a valve-command packet."""
    return COMMAND.pack(MAGIC, PROTOCOL_VERSION, KIND_COMMAND, seq, *u)


def _check_header(data: bytes, kind: int, size: int) -> int:
    """The packet's seq, if `data` is a packet of `kind` and `size`; PacketError otherwise."""
    if len(data) < HEADER.size:
        raise PacketError(f"{len(data)} bytes: shorter than the {HEADER.size}-byte header")
    magic, version, got_kind, seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError(f"magic {magic!r}, expected {MAGIC!r}")
    if version != PROTOCOL_VERSION:
        raise PacketError(f"protocol version {version}, expected {PROTOCOL_VERSION}")
    if got_kind != kind:
        raise PacketError(f"packet kind {got_kind}, expected {kind}")
    if len(data) != size:
        raise PacketError(f"{len(data)} bytes, expected {size}")
    return seq


def decode_sensors(data: bytes) -> SensorPacket:
    """The sensor packet in `data` (PacketError if it is not one)."""
    _check_header(data, KIND_SENSORS, SENSORS.size)
    fields = SENSORS.unpack(data)
    values = np.array(fields[8:], dtype=np.float64)
    return SensorPacket(seq=fields[3], stamp_ns=fields[4], command_seq=fields[5],
                        vented=bool(fields[6] & FLAG_VENTED), q=values[:N_JOINTS],
                        qdot=values[N_JOINTS:2 * N_JOINTS], pressure_kpa=values[2 * N_JOINTS:])


def decode_request(data: bytes) -> tuple[int, np.ndarray | None]:
    """(seq, u) of the command packet in `data`, or (seq, None) of a hello (PacketError otherwise)."""
    if len(data) >= HEADER.size and HEADER.unpack_from(data)[2] == KIND_HELLO:
        return _check_header(data, KIND_HELLO, HEADER.size), None
    seq = _check_header(data, KIND_COMMAND, COMMAND.size)
    return seq, np.array(COMMAND.unpack(data)[4:], dtype=np.float64)
