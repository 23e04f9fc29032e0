"""Resampling a recorded demonstration onto the controller's grid: the zero-order hold.

`demonstration(recording, layout, dt_ns, namespace)` validates every message of the
demonstration topics with the contract decoders (`adroit_msgs_py.sensors`) and
resamples them onto the controller's grid ``t_k = t_0 + k*dt``, a `DemoTrajectory`:

* Time base: the hand driver's frame time. Sensor streams (joint, cylinder,
  tactile, mocap) are placed at their header stamps. Inputs (valve commands,
  glove) are placed on the frames by one of two rules:

  - lockstep (the recording's ``custom_data`` says ``adroit/timing: lockstep``,
    `TIMING_KEY`, as `adroit demo record --operator` writes it): the recording
    starts at the episode's first frame and the sim sends one frame per command,
    so the j-th valve command (in the order of its topic) answers the j-th frame.
    A glove message belongs to the frame whose stamp it carries (the operator
    node stamps it so, and the lockstep teleop answers a frame only with that
    message); glove messages stamped at no frame are dropped, a resent duplicate
    counts once. Neither depends on the order in which the recorder received the
    topics, which is not defined across topics.
  - otherwise (realtime, or a recording that does not say): each input is placed
    at the stamp of the newest ``joint_states`` frame received before it, the
    frame a controller ticking on the latest messages had seen. Inputs received
    before the first frame are dropped.
* Zero-order hold: the value of a stream at ``t_k`` is its latest sample
  placed at or before ``t_k`` -- what the controller, sampling the latest
  message of each stream once a period (`adroit_msgs_py.timing.CONTROL_PERIOD_S`),
  sees (docs/architecture.md, Time modes). Nothing is interpolated.
* Grid: ``t_0`` is the first time at which every required stream (state
  streams and valve commands) has a sample; the grid ends at the last time
  every state stream still has fresh samples, and at most one period after the
  last valve command. States x_t are on ``t_0 .. t_T`` (T + 1 points),
  controls u_t on ``t_0 .. t_{T-1}`` (u_t is held over [t_k, t_k + dt)).
* Heading: the value the recording stores, else the tube's heading in the first
  state (`recorded_heading`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from adroit_msgs_py import names
from adroit_msgs_py.geometry import heading_of_rotvec
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.state import assemble_state
from adroit_learner_node.demo import topics as demo_topics
from adroit_learner_node.demo.recording import Recording, TopicRecord, read_only
from adroit_learner_node.demo.topics import (
    HEADING_KEY,
    LEGACY_HEADING_KEY,
    TIMING_KEY,
    DemoTopic,
    resolve,
)
from adroit_learner_node.demo.trajectory import DemoTrajectory

_NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Stream:
    """One decoded stream placed on the sensor time base.

    Attributes:
        stamps_ns: (N,) int64 non-decreasing placement times, ns.
        values: named (N, d) arrays.
    """

    stamps_ns: np.ndarray
    values: Mapping[str, np.ndarray]


def hold_indices(stamps_ns: np.ndarray, grid_ns: np.ndarray) -> np.ndarray:
    """Zero-order hold: index of the latest sample at or before each grid time, -1 if none.

    Args:
        stamps_ns: (N,) non-decreasing sample times.
        grid_ns: (M,) grid times.

    Returns:
        (M,) int indices into the samples.
    """
    return np.searchsorted(np.asarray(stamps_ns), np.asarray(grid_ns), side="right") - 1


def resample_hold(stream: Stream, grid_ns: np.ndarray, what: str) -> dict[str, np.ndarray]:
    """Every array of `stream` held on `grid_ns` (M,): named (M, d) arrays."""
    idx = hold_indices(stream.stamps_ns, grid_ns)
    if len(idx) and idx[0] < 0:
        raise ValueError(f"{what}: no sample at or before t = {grid_ns[0]} ns")
    return {key: value[idx] for key, value in stream.values.items()}


def required_topics(layout: StateLayout) -> tuple[DemoTopic, ...]:
    """Topics a demonstration of `layout` cannot do without."""
    base = (demo_topics.JOINTS, demo_topics.CYLINDERS, demo_topics.VALVES)
    if layout.has_object:
        return base + (demo_topics.OBJECT_POSE, demo_topics.OBJECT_TWIST)
    return base


def demonstration(rec: Recording, layout: StateLayout, dt_ns: int, ns: str) -> DemoTrajectory:
    """The demonstration in `rec` (topics in namespace `ns`) held on a grid of period `dt_ns`.

    Raises:
        ValueError: a required topic missing or empty, a message breaking the contract,
            time running backwards, too short, or (lockstep) more valve commands than frames.
    """
    required = required_topics(layout)
    _check_present(rec, ns, required)
    streams = _decode_all(rec, ns)
    state_streams = [t.name for t in required if t.sensor_time]
    grid = _grid(streams, state_streams, dt_ns)
    held = _hold_all(streams, grid, [*state_streams, demo_topics.VALVES.name])
    x = read_only(_states(layout, held, len(grid)))
    glove = held.get(demo_topics.GLOVE.name, {}).get("position")
    obs = {key: held[t.name][field_] for key, t, field_ in _OBSERVATIONS if t.name in held}
    custom = MappingProxyType(dict(rec.custom_data))
    return DemoTrajectory(
        x=x, u=read_only(np.ascontiguousarray(held[demo_topics.VALVES.name]["u"][:-1])),
        q_hat=read_only(x[:, layout.slice("q")].copy()), dt=dt_ns / _NS_PER_S,
        heading=recorded_heading(custom, x, layout), layout=layout,
        glove=None if glove is None else read_only(glove), source=str(rec.path), metadata=custom,
        t_ns=read_only(grid), observations=MappingProxyType(obs), counts=MappingProxyType(rec.counts()),
        max_hold_s=MappingProxyType({name: _max_hold(streams[name], grid) for name in held}), namespace=ns,
    )


def recorded_heading(custom_data: Mapping[str, str], x: np.ndarray, layout: StateLayout) -> float | None:
    """The tube's initial heading, rad: the exact value the recording stores (`HEADING_KEY`,
    or `LEGACY_HEADING_KEY` in older files), else the heading of the tube in the first state
    (a glove recording); None if neither is there."""
    for key in (HEADING_KEY, LEGACY_HEADING_KEY):
        if key in custom_data:
            return float(custom_data[key])
    if layout.has_object:
        return heading_of_rotvec(x[0, layout.slice("obj_rot")])
    return None


def _hold_all(streams: Mapping[str, Stream], grid: np.ndarray, required: Sequence[str]) -> dict:
    """Every required stream held on `grid`, and each optional one that has a sample by `grid[0]`."""
    return {name: resample_hold(stream, grid, name) for name, stream in streams.items()
            if name in required or _covers(stream, grid)}


_OBSERVATIONS = (("tactile", demo_topics.TACTILE, "effort"), ("markers", demo_topics.MARKERS, "markers"))
"""(observation name, topic, decoded array) of the optional sensor streams a demonstration carries."""


def _check_present(rec: Recording, ns: str, required: Sequence[DemoTopic]) -> None:
    missing = sorted(resolve(ns, t.name) for t in required if not len(rec.topics.get(resolve(ns, t.name), ())))
    if missing:
        raise ValueError(
            f"not a demonstration: required topics missing or empty: {missing} "
            f"(recorded: {sorted(n for n, t in rec.topics.items() if len(t))}; namespace {ns!r})"
        )


def _decode_all(rec: Recording, ns: str) -> dict[str, Stream]:
    """Every recorded demonstration topic, validated and placed on the sensor time base."""
    joints = rec.topic(resolve(ns, demo_topics.JOINTS.name))
    frames = _decode(joints, demo_topics.JOINTS)
    lockstep = rec.custom_data.get(TIMING_KEY) == names.TIMING_LOCKSTEP
    streams = {}
    for topic in demo_topics.DEMO_TOPICS:
        record = rec.topics.get(resolve(ns, topic.name))
        if record is None or not len(record):
            continue
        if record.type_name != topic.type_name:
            raise ValueError(f"{record.name} has type {record.type_name}, expected {topic.type_name}")
        decoded = frames if topic is demo_topics.JOINTS else _decode(record, topic)
        if topic.sensor_time:
            streams[topic.name] = decoded
        elif not lockstep:
            streams[topic.name] = _place_by_receive_order(record, decoded, joints, frames)
        elif topic is demo_topics.VALVES:
            streams[topic.name] = _place_commands_in_order(record, decoded, frames)
        else:
            streams[topic.name] = _place_at_frame_stamps(decoded, frames)
    return streams


def _decode(record: TopicRecord, topic: DemoTopic) -> Stream:
    """Decode with the contract decoder; stamps from the messages (or receive times for inputs)."""
    stamps, rows = [], []
    for i, msg in enumerate(record.messages):
        try:
            stamp, values = _split(topic, topic.decode(msg))
        except ValueError as err:
            raise ValueError(f"{record.name} message {i}: {err}") from None
        stamps.append(record.log_ns[i] if stamp is None else stamp)
        rows.append(values)
    stamps_ns = np.asarray(stamps, dtype=np.int64)
    if topic.sensor_time:
        _check_monotonic(record.name, stamps_ns)
    return Stream(stamps_ns, {k: np.stack([r[k] for r in rows]) for k in rows[0]})


def _split(topic: DemoTopic, decoded) -> tuple[int | None, dict[str, np.ndarray]]:
    """(stamp or None, named arrays) of one decoded message of `topic`."""
    if topic is demo_topics.VALVES:
        return None, {"u": decoded}
    if topic in (demo_topics.OBJECT_POSE, demo_topics.OBJECT_TWIST):
        keys = ("pos", "quat") if topic is demo_topics.OBJECT_POSE else ("linvel", "angvel")
        return decoded[0], dict(zip(keys, decoded[1:]))
    if topic is demo_topics.MARKERS:
        return decoded[0], {"markers": decoded[1]}
    values = {f: getattr(decoded, f) for f in ("position", "velocity", "effort")
              if getattr(decoded, f) is not None}
    return decoded.stamp_ns, values


def _check_monotonic(name: str, stamps_ns: np.ndarray) -> None:
    back = np.flatnonzero(np.diff(stamps_ns) < 0)
    if len(back):
        i = int(back[0]) + 1
        raise ValueError(
            f"{name}: header stamps go backwards at message {i} ({stamps_ns[i - 1]} -> {stamps_ns[i]} ns): "
            "a reset or a second publisher during the recording? Record one episode per file"
        )


def _place_by_receive_order(record: TopicRecord, decoded: Stream, joints: TopicRecord, frames: Stream) -> Stream:
    """Realtime: place input messages at the stamp of the newest joint frame received before each."""
    k = np.searchsorted(joints.log_ns, record.log_ns, side="right") - 1
    keep = k >= 0
    return Stream(frames.stamps_ns[k[keep]], {key: v[keep] for key, v in decoded.values.items()})


def _place_commands_in_order(record: TopicRecord, decoded: Stream, frames: Stream) -> Stream:
    """Lockstep: the j-th command answers the j-th frame (one frame per command, from frame 0)."""
    n = len(record)
    if n > len(frames.stamps_ns):
        raise ValueError(
            f"{record.name}: {n} commands for {len(frames.stamps_ns)} frames, but in lockstep each command "
            "answers one frame: the recording must start at the episode's first frame")
    return Stream(frames.stamps_ns[:n], dict(decoded.values))


def _place_at_frame_stamps(decoded: Stream, frames: Stream) -> Stream:
    """Lockstep: each stamped input at its own stamp if a frame has it, once per stamp; others dropped."""
    stamps, first = np.unique(decoded.stamps_ns, return_index=True)
    keep = first[np.isin(stamps, frames.stamps_ns)]
    return Stream(decoded.stamps_ns[keep], {key: v[keep] for key, v in decoded.values.items()})


def _grid(streams: Mapping[str, Stream], state_streams: Sequence[str], dt_ns: int) -> np.ndarray:
    """(T+1,) grid times: from when every required stream has a sample to the end of the states."""
    valves = streams[demo_topics.VALVES.name].stamps_ns
    if not len(valves):
        raise ValueError(f"no {demo_topics.VALVES.name} message was received after the first "
                         f"{demo_topics.JOINTS.name} frame")
    t0 = max([int(streams[n].stamps_ns[0]) for n in state_streams] + [int(valves[0])])
    t_end = min([int(streams[n].stamps_ns[-1]) for n in state_streams] + [int(valves[-1]) + dt_ns])
    steps = (t_end - t0) // dt_ns
    if steps < 1:
        raise ValueError(f"the demonstration covers {max(0, t_end - t0) / _NS_PER_S:.3f} s of "
                         f"commanded motion, less than one control period ({dt_ns / _NS_PER_S} s)")
    return t0 + dt_ns * np.arange(steps + 1, dtype=np.int64)


def _covers(stream: Stream, grid: np.ndarray) -> bool:
    return len(stream.stamps_ns) > 0 and stream.stamps_ns[0] <= grid[0]


def _max_hold(stream: Stream, grid: np.ndarray) -> float:
    idx = hold_indices(stream.stamps_ns, grid)
    return float(np.max(grid - stream.stamps_ns[idx])) / _NS_PER_S


def _states(layout: StateLayout, held: Mapping[str, Mapping[str, np.ndarray]], n: int) -> np.ndarray:
    """(n, layout.dim) states assembled from the held streams."""
    joints, cylinders = held[demo_topics.JOINTS.name], held[demo_topics.CYLINDERS.name]
    pose = held.get(demo_topics.OBJECT_POSE.name, {})
    twist = held.get(demo_topics.OBJECT_TWIST.name, {})

    def obj(part: Mapping[str, np.ndarray], key: str, k: int) -> np.ndarray | None:
        return part[key][k] if key in part else None

    return np.stack([
        assemble_state(layout, joints["position"][k], joints["velocity"][k], cylinders["position"][k],
                       obj(pose, "pos", k), obj(pose, "quat", k), obj(twist, "linvel", k),
                       obj(twist, "angvel", k))
        for k in range(n)
    ])


__all__ = [
    "Stream",
    "demonstration",
    "hold_indices",
    "recorded_heading",
    "required_topics",
    "resample_hold",
]
