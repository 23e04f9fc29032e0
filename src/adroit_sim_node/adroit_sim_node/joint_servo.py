"""The joint servo through the valves, the paper's equation 2, with an optional velocity term:

    u = clip(k * J_tendon (q - q^c + d * qdot), -1, 1)

J_tendon (40, 24) holds the fixed-tendon length coefficients dL_i/dq_j (m/rad)
of the 40 antagonistic tendons (rows `CYLINDER_NAMES`, columns `JOINT_NAMES`;
`model.tendon_jacobian`), k (1/m) is the gain and d (s) the damping time;
d = 0 is equation 2 exactly. The glove teleoperation (`adroit_policy_node.teleop`)
servoes to the glove's angles q^c; the sim's homing (`homing`) to an initial pose.

Why the sign: a cylinder can only pull, shortening its tendon. When moving q
toward the target q^c would shorten tendon i, J_i (q^c - q) < 0, i.e.
J_i (q - q^c) > 0, and the valve must fill (u_i > 0); the antagonist, which
would lengthen, vents (u_i < 0).

Why the velocity term: a valve command sets the rate of pressure change, so
equation 2 is an integral law on tendon force. On the simulated hand it makes a
finger oscillate around the target for every gain tried (5-500 1/m: a 0.5 rad
FFJ2 step swings between 0 and 1 rad for 5 s); a human in the loop compensates,
a scripted operator does not. With d = 0.2 s and k = 20 1/m the same step
settles within 0.02 rad in 0.5 s, and random poses within 0.03 rad mean error
(measured with the MuJoCo driver, lockstep 20 Hz).
"""

from __future__ import annotations

import numpy as np
from adroit_msgs_py.layout import COMMAND_LIMIT, N_CYLINDERS, N_JOINTS

DEFAULT_GAIN = 20.0
"""k, 1/m: with tendon moment arms of about 1 cm, a 0.5 rad error gives u = 0.1."""
DEFAULT_DAMPING_S = 0.2
"""d, s: the velocity term that keeps the integral law from oscillating (0 = equation 2)."""


class JointServo:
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

    def command(self, q: np.ndarray, q_target: np.ndarray, qdot: np.ndarray | None = None) -> np.ndarray:
        """(40,) valve commands from joint angles q (24,) rad, target angles q_target (24,) rad
        and joint velocities qdot (24,) rad/s (needed when damping_s > 0)."""
        error = q - q_target
        if self.damping_s > 0.0:
            if qdot is None:
                raise ValueError("qdot: required when damping_s > 0")
            error = error + self.damping_s * qdot
        return np.clip(self.gain * (self.jacobian @ error), -COMMAND_LIMIT, COMMAND_LIMIT)
