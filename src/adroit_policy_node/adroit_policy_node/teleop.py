"""Glove teleoperation, the paper's equation 2, with an optional velocity term:

    u = clip(k * J_tendon (q - q^c + d * qdot), -1, 1)

J_tendon (40, 24) holds the fixed-tendon length coefficients dL_i/dq_j (m/rad)
of the 40 antagonistic tendons (rows `CYLINDER_NAMES`, columns `JOINT_NAMES`),
k (1/m) is the gain and d (s) the damping time; d = 0 is equation 2 exactly.

Why the sign: a cylinder can only pull, shortening its tendon. When moving q
toward the glove angle q^c would shorten tendon i, J_i (q^c - q) < 0, i.e.
J_i (q - q^c) > 0, and the valve must fill (u_i > 0); the antagonist, which
would lengthen, vents (u_i < 0).

Why the velocity term: a valve command sets the rate of pressure change, so
equation 2 is an integral law on tendon force. On the simulated hand it makes a
finger oscillate around the glove angle for every gain tried (5-500 1/m: a
0.5 rad FFJ2 step swings between 0 and 1 rad for 5 s); a human in the loop
compensates, a scripted operator does not. With d = 0.2 s and k = 20 1/m the
same step settles within 0.02 rad in 0.5 s, and random poses within 0.03 rad
mean error (measured with the MuJoCo driver, lockstep 20 Hz).

`GloveForFrame` pairs each hand frame with the glove message stamped for it (lockstep).
"""

from __future__ import annotations

import numpy as np

from adroit_msgs_py.layout import N_CYLINDERS, N_JOINTS
from adroit_policy_node.episode import COMMAND_LIMIT

DEFAULT_GAIN = 20.0
"""k, 1/m: with tendon moment arms of about 1 cm, a 0.5 rad error gives u = 0.1."""
DEFAULT_DAMPING_S = 0.2
"""d, s: the velocity term that keeps the integral law from oscillating (0 = equation 2)."""
GLOVE_CAPACITY = 64
"""Glove messages for frames not yet seen that lockstep keeps (the oldest stamps go first)."""


class TeleopMapping:
    """u = clip(gain * J (q - q^c + damping_s * qdot), -1, 1) for a fixed tendon Jacobian."""

    def __init__(self, jacobian: np.ndarray, gain: float = DEFAULT_GAIN, damping_s: float = DEFAULT_DAMPING_S):
        """Args: jacobian (40, 24) m/rad; gain (1/m) finite > 0; damping_s (s) finite >= 0."""
        jacobian = np.array(jacobian, dtype=np.float64)
        if jacobian.shape != (N_CYLINDERS, N_JOINTS) or not np.all(np.isfinite(jacobian)):
            raise ValueError(f"jacobian: expected finite ({N_CYLINDERS}, {N_JOINTS}), got {jacobian.shape}")
        if not (np.isfinite(gain) and gain > 0.0):
            raise ValueError(f"gain: expected a finite value > 0 (1/m), got {gain}")
        if not (np.isfinite(damping_s) and damping_s >= 0.0):
            raise ValueError(f"damping_s: expected a finite value >= 0 (s), got {damping_s}")
        self.jacobian = jacobian
        self.gain = float(gain)
        self.damping_s = float(damping_s)

    def command(self, q: np.ndarray, q_glove: np.ndarray, qdot: np.ndarray | None = None) -> np.ndarray:
        """(40,) valve commands from joint angles q (24,) rad, glove angles q_glove (24,) rad
        and joint velocities qdot (24,) rad/s (needed when damping_s > 0)."""
        error = q - q_glove
        if self.damping_s > 0.0:
            if qdot is None:
                raise ValueError("qdot: required when damping_s > 0")
            error = error + self.damping_s * qdot
        return np.clip(self.gain * (self.jacobian @ error), -COMMAND_LIMIT, COMMAND_LIMIT)


class GloveForFrame:
    """Lockstep pairing of each hand frame with the glove message stamped for it.

    Frames and glove messages arrive on two topics, in either order. A frame is
    answered once the glove message with its stamp is there, whichever came first;
    glove messages for frames not seen yet are kept (up to `capacity`). Only the
    newest frame waits: a lockstep sim sends the next frame only after an answer, so
    a newer frame means the older one will never be answered (a reset), and answering
    it late would advance the sim twice. Glove messages stamped at or before the last
    answered frame are stale (resent duplicates) and ignored; a frame stamped at or
    before it means the sim started again, and every kept glove message is dropped.

    Attributes:
        capacity: glove messages kept at most.
        superseded: frames replaced by a newer frame before their glove message came.
    """

    def __init__(self, capacity: int = GLOVE_CAPACITY):
        self.capacity = capacity
        self.superseded = 0
        self._gloves: dict[int, np.ndarray] = {}
        self._waiting: tuple[int, object] | None = None
        self._answered_ns: int | None = None

    @property
    def waiting_ns(self) -> int | None:
        """Stamp of the frame waiting for its glove message, or None."""
        return None if self._waiting is None else self._waiting[0]

    @property
    def newest_glove_ns(self) -> int | None:
        """Stamp of the newest kept glove message, or None (for reports)."""
        return max(self._gloves, default=None)

    def add_frame(self, stamp_ns: int, frame: object) -> tuple[object, np.ndarray] | None:
        """A new hand frame: (frame, its glove angles) if it can be answered now, else None."""
        if self._answered_ns is not None and stamp_ns <= self._answered_ns:
            self._gloves.clear()
            self._answered_ns = None
        if self._waiting is not None:
            self.superseded += 1
        self._waiting = (stamp_ns, frame)
        return self._match()

    def add_glove(self, stamp_ns: int, q_glove: np.ndarray) -> tuple[object, np.ndarray] | None:
        """A glove message: (the frame it answers, its angles) if that frame is waiting, else None."""
        if self._answered_ns is not None and stamp_ns <= self._answered_ns:
            return None
        self._gloves[stamp_ns] = q_glove
        while len(self._gloves) > self.capacity:
            del self._gloves[min(self._gloves)]
        return self._match()

    def _match(self) -> tuple[object, np.ndarray] | None:
        if self._waiting is None or self._waiting[0] not in self._gloves:
            return None
        stamp_ns, frame = self._waiting
        q_glove = self._gloves.pop(stamp_ns)
        self._waiting, self._answered_ns = None, stamp_ns
        self._gloves = {s: q for s, q in self._gloves.items() if s > stamp_ns}
        return frame, q_glove
