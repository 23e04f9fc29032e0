"""Sensor noise and the two-marker estimate of the tube's pose and twist (paper 4.1).

The PhaseSpace system sees one marker at each end of the tube. Two points fix
the tube's position (their midpoint) and axis, but not its roll about that axis:
the orientation estimate is the minimal rotation taking world x onto the axis
(zero roll), and the angular velocity estimate is the part perpendicular to the
axis, w = d x (v_pos - v_neg) / |d|^2 with d = p_pos - p_neg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from adroit_msgs_py.geometry import cross3, quat_from_x_axis


@dataclass(frozen=True)
class NoiseConfig:
    """Standard deviations of the zero-mean Gaussian noise of each sensor group.

    Defaults are small, as on the robot ("relatively low noise", paper 4.1).
    Field names are the ``noise.<field>`` ROS parameters.

    Attributes:
        joint_position_rad: potentiometer angle noise, rad.
        joint_velocity_rad_s: joint velocity noise, rad/s.
        pressure_kpa: pressure sensor noise, kPa (tendon forces are p * A of the measured p).
        touch_n: touch sensor noise, N (readings are clipped at 0).
        marker_position_m: mocap marker position noise, m.
        marker_velocity_m_s: mocap marker velocity noise, m/s.
    """

    joint_position_rad: float = 0.001
    joint_velocity_rad_s: float = 0.01
    pressure_kpa: float = 0.5
    touch_n: float = 0.01
    marker_position_m: float = 0.0005
    marker_velocity_m_s: float = 0.005

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"noise.{f.name}: expected a finite value >= 0, got {value}")

    @classmethod
    def zero(cls) -> "NoiseConfig":
        """No noise at all (tests of exact behavior)."""
        return cls(**{f.name: 0.0 for f in fields(cls)})


def noisy(values: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """`values` plus N(0, std^2) noise; the generator is advanced even when std is 0.

    Always drawing keeps the noise of the other groups independent of this one's
    setting, so changing one std does not reshuffle the others.
    """
    return values + std * rng.standard_normal(values.shape)


@dataclass(frozen=True)
class ObjectEstimate:
    """The tube's pose and twist as estimated from its two markers (world frame).

    Attributes:
        pos: (3,) midpoint of the markers, m.
        quat_wxyz: (4,) zero-roll orientation with body x along the tube axis.
        linvel: (3,) mean marker velocity, m/s.
        angvel: (3,) angular velocity perpendicular to the axis, rad/s.
    """

    pos: np.ndarray
    quat_wxyz: np.ndarray
    linvel: np.ndarray
    angvel: np.ndarray


def estimate_object(markers: np.ndarray, marker_vel: np.ndarray) -> ObjectEstimate:
    """Estimate from marker positions (2, 3) m and velocities (2, 3) m/s, `MARKER_NAMES` order."""
    axis = markers[0] - markers[1]
    dvel = marker_vel[0] - marker_vel[1]
    return ObjectEstimate(
        pos=0.5 * (markers[0] + markers[1]),
        quat_wxyz=quat_from_x_axis(axis),
        linvel=0.5 * (marker_vel[0] + marker_vel[1]),
        angvel=cross3(axis, dvel) / float(axis @ axis),
    )
