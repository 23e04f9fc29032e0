"""Assembly of complete sensor frames from the separate sensor streams (ROS-free).

Each stream contributes named values (decoded from its message by the node):

    joint_states      q, qdot (rad, rad/s), joint_effort (N*m; None if not measured)
    cylinder_states   pressure (kPa), tendon_force (N)
    tactile_states    tactile (N)                           hands with touch sensors
    mocap/markers     markers (6,) m                       object layouts only
    mocap/object_pose obj_pos (m), obj_quat (w, x, y, z)    object layouts only
    mocap/object_twist obj_linvel (m/s), obj_angvel (rad/s) object layouts only

What the hand measures (its driver's sensor groups, `adroit_sim_node.driver.SENSOR_GROUPS`)
decides which streams a frame needs: no tactile_states without touch, no mocap
streams without the object's pose, and an observation whose sensor is missing is
left out of the frame (never filled with zeros). An object layout on a hand
without the object's pose cannot make frames at all (`layout_problem`).

Lockstep: a frame is complete when every required stream has delivered the
same stamp; `add` returns it once, when its last part arrives. The stamp alone
does not identify a frame: the sim's ``reset`` does not advance time, so frame 0
of an episode carries the stamp of the previous episode's last frame. A second
complete set of messages with an old stamp is therefore a new frame (a reset),
while a re-sent part of an answered frame only opens a partial entry that is
dropped once newer stamps pass it. Realtime: `latest_frame` combines
the newest value of each stream (stamped with the joint_states stamp) and
`stale` reports streams older than a limit, by the monotonic receipt time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.state import assemble_state
from adroit_sim_node.driver import (
    SENSOR_GROUPS,
    SENSOR_OBJECT_POSE,
    SENSOR_TOUCH,
    Capabilities,
)

from adroit_msgs_py import names
from adroit_policy_node.episode import (
    OBS_JOINT_EFFORT,
    OBS_MARKERS,
    OBS_TACTILE,
    OBS_TENDON_FORCE,
    OBSERVATION_SENSORS,
    Frame,
)

HAND_STREAMS = (names.JOINT_STATES, names.CYLINDER_STATES, names.TACTILE_STATES)
OBJECT_STREAMS = (names.MOCAP_MARKERS, names.MOCAP_OBJECT_POSE, names.MOCAP_OBJECT_TWIST)
STREAM_SENSORS = {names.TACTILE_STATES: SENSOR_TOUCH, **{s: SENSOR_OBJECT_POSE for s in OBJECT_STREAMS}}
"""The optional sensor group whose topic each stream is; a hand without it publishes no such stream."""
ALL_SENSORS = frozenset(SENSOR_GROUPS)
"""What the controller assumes the hand measures until its description (hand_info) arrives."""
PENDING_STAMPS = 8
"""Incomplete stamps kept in lockstep; older partial frames are dropped."""

Values = Mapping[str, np.ndarray]


def required_streams(layout: StateLayout, measures: frozenset[str] = ALL_SENSORS) -> tuple[str, ...]:
    """The streams a frame of `layout` needs from a hand that measures the sensor groups `measures`."""
    streams = HAND_STREAMS + (OBJECT_STREAMS if layout.has_object else ())
    return tuple(s for s in streams if s not in STREAM_SENSORS or STREAM_SENSORS[s] in measures)


def layout_problem(layout: StateLayout, hand: Capabilities) -> str | None:
    """Why frames of `layout` cannot be made from the hand `hand` describes, or None."""
    if layout.has_object and SENSOR_OBJECT_POSE not in hand.measures:
        return (f"state layout {layout.name!r} needs sensor {SENSOR_OBJECT_POSE!r} (the object's pose), which "
                f"driver {hand.driver!r} does not measure: no policy can run; use layout 'hand' or a hand with "
                f"motion capture")
    return None


def build_frame(layout: StateLayout, stamp_ns: int, v: Values, measures: frozenset[str] = ALL_SENSORS) -> Frame:
    """A `Frame` from the merged values of all required streams (ValueError if one is unusable).

    Observations of sensor groups not in `measures`, or missing (None), are left out."""
    obj = (v.get("obj_pos"), v.get("obj_quat"), v.get("obj_linvel"), v.get("obj_angvel"))
    x = assemble_state(layout, v["q"], v["qdot"], v["pressure"], *obj)
    values = {OBS_TACTILE: v.get("tactile"), OBS_JOINT_EFFORT: v.get("joint_effort"),
              OBS_TENDON_FORCE: v["tendon_force"]}
    if layout.has_object:
        values[OBS_MARKERS] = v.get("markers")
    obs = {name: a for name, a in values.items()
           if a is not None and (name not in OBSERVATION_SENSORS or OBSERVATION_SENSORS[name] in measures)}
    return Frame(stamp_ns=stamp_ns, x=x, observations=obs)


class FrameAssembler:
    """Joins the sensor streams of one layout into frames, for a hand that measures `measures`."""

    def __init__(self, layout: StateLayout, measures: frozenset[str] = ALL_SENSORS):
        self.layout = layout
        self.measures = frozenset(measures)
        self.streams = required_streams(layout, self.measures)
        self.can_build = not (layout.has_object and SENSOR_OBJECT_POSE not in self.measures)
        """False for an object layout on a hand without the object's pose: messages are only noted."""
        self._pending: dict[int, dict[str, Values]] = {}
        self._latest: dict[str, tuple[int, Values, float]] = {}
        self.partial_frames = 0
        """Incomplete frames dropped (a part was malformed or never came)."""

    def add(self, stream: str, stamp_ns: int, values: Values, received_s: float) -> Frame | None:
        """Record one decoded message; returns the frame it completes (lockstep), else None."""
        if stream not in self.streams:
            return None
        self._latest[stream] = (stamp_ns, values, received_s)
        if not self.can_build:
            return None
        parts = self._pending.setdefault(stamp_ns, {})
        parts[stream] = values
        if len(parts) < len(self.streams):
            self._trim()
            return None
        del self._pending[stamp_ns]
        older = [s for s in self._pending if s < stamp_ns]  # in-order streams cannot complete them now
        for s in older:
            del self._pending[s]
        self.partial_frames += len(older)
        merged = {k: a for p in parts.values() for k, a in p.items()}
        return build_frame(self.layout, stamp_ns, merged, self.measures)

    def _trim(self) -> None:
        while len(self._pending) > PENDING_STAMPS:
            del self._pending[min(self._pending)]
            self.partial_frames += 1

    def stale(self, now_s: float, max_age_s: float) -> tuple[str, ...]:
        """Streams never received or last received more than `max_age_s` before `now_s` (monotonic s)."""
        return tuple(s for s in self.streams
                     if now_s - self._latest.get(s, (0, {}, -math.inf))[2] > max_age_s)

    def latest_frame(self) -> Frame:
        """The newest value of every stream as one frame (realtime); KeyError if a stream is missing,
        ValueError if frames of this layout cannot be made."""
        if not self.can_build:
            raise ValueError(f"layout {self.layout.name!r} needs {SENSOR_OBJECT_POSE!r}, which the hand lacks")
        missing = [s for s in self.streams if s not in self._latest]
        if missing:
            raise KeyError(f"no message yet on {missing}")
        merged = {k: a for s in self.streams for k, a in self._latest[s][1].items()}
        return build_frame(self.layout, self._latest[names.JOINT_STATES][0], merged, self.measures)

    def latest_received_s(self) -> float:
        """Monotonic receipt time (s) of the newest message of any required stream."""
        return max((r[2] for r in self._latest.values()), default=-math.inf)
