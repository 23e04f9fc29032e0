"""Glove teleoperation: the paper's equation 2 from the glove's angles, paired with each frame.

The law is the joint servo of the hand (`adroit_sim_node.joint_servo.JointServo`):

    u = clip(k * J_tendon (q - q^c + d * qdot), -1, 1)

with the glove's angles as the target q^c; d = 0 is equation 2 exactly, and the module
`joint_servo` says why the sign and the velocity term are what they are.

`GloveForFrame` pairs each hand frame with the glove message stamped for it (lockstep).
"""

from __future__ import annotations

import numpy as np

GLOVE_CAPACITY = 64
"""Glove messages for frames not yet seen that lockstep keeps (the oldest stamps go first)."""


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
