"""Homing: a hand that cannot reset itself is brought to a joint posture through its valves.

A real hand is not teleported to an episode's initial state. The sim node's ``reset``
then servoes the joints towards the initial posture with the joint servo
(`joint_servo.JointServo`, the paper's equation 2 with damping), one command per sensor
frame, until they settle: every actuated joint slower than `SETTLE_SPEED_RAD_S` for
`SETTLE_S`, either within `TOLERANCE_RAD` of its target or after at least `MIN_HOMING_S`
(a joint held off its target by gravity or a limit settles where it can, and the answer
says how far off it is). It gives up at its timeout. Where the object goes is for a
person to arrange (the learner asks for it); homing moves only the hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from adroit_msgs_py.layout import ACTUATED_JOINTS, JOINT_NAMES

from adroit_sim_node.joint_servo import JointServo

TOLERANCE_RAD = 0.05
"""A joint within this of its target is home."""
SETTLE_SPEED_RAD_S = 0.05
"""A joint slower than this is at rest."""
SETTLE_S = 0.3
"""How long every joint must stay at rest."""
MIN_HOMING_S = 1.0
"""Joints at rest but off target are accepted only after this long (they start at rest too)."""

_ACTUATED = np.array([JOINT_NAMES.index(j) for j in ACTUATED_JOINTS])


@dataclass(frozen=True)
class HomingResult:
    """How a homing ended.

    Attributes:
        settled: the joints came to rest (False: the timeout ended it).
        max_joint_error_rad: the largest |q - target| over the actuated joints at the end.
        worst_joint: the joint with that error.
        duration_s: how long it took.
    """

    settled: bool
    max_joint_error_rad: float
    worst_joint: str
    duration_s: float

    def describe(self) -> str:
        state = "settled" if self.settled else "did not settle"
        return (f"homing {state} in {self.duration_s:.2f} s; largest joint error "
                f"{self.max_joint_error_rad:.3f} rad at {self.worst_joint}")


class Homing:
    """One homing run: feed it each reading with `update` until it returns None."""

    def __init__(self, target_q: np.ndarray, servo: JointServo, timeout_s: float, started_s: float):
        self.target_q = np.asarray(target_q, dtype=np.float64)
        self.servo = servo
        self.timeout_s = float(timeout_s)
        self.started_s = float(started_s)
        self._rest_since: float | None = None
        self.result: HomingResult | None = None

    def update(self, q: np.ndarray, qdot: np.ndarray, now_s: float) -> np.ndarray | None:
        """The next valve command (40,), or None once finished (then `result` is set)."""
        error = np.abs(np.asarray(q)[_ACTUATED] - self.target_q[_ACTUATED])
        at_rest = bool(np.max(np.abs(np.asarray(qdot)[_ACTUATED])) < SETTLE_SPEED_RAD_S)
        elapsed = now_s - self.started_s
        if at_rest and (np.max(error) < TOLERANCE_RAD or elapsed >= MIN_HOMING_S):
            self._rest_since = now_s if self._rest_since is None else self._rest_since
        else:
            self._rest_since = None
        settled = self._rest_since is not None and now_s - self._rest_since >= SETTLE_S
        if settled or elapsed >= self.timeout_s:
            worst = int(np.argmax(error))
            self.result = HomingResult(settled, float(error[worst]), ACTUATED_JOINTS[worst], elapsed)
            return None
        return self.servo.command(q, self.target_q, qdot)
