"""Tube pickup (paper section 7): the task, its success rule (paper section 8.2) and figures.

Variants: ``demo`` (learning from a demonstration with the shaping cost
||q - q_hat_t||^2 + 0.1||u||^2 + 50 (z - 0.12)^2) and ``scratch`` (the paper's
from-scratch cost, `pickup_scratch_cost`).

A trial succeeds when, at the end of the episode,

* the tube is **stationary**: over the last `SuccessRule.frames` frames its
  linear speed stays below `max_speed_m_s` and its angular speed below
  `max_angular_rad_s` (a tube sliding out of the hand, or swinging, fails);
* **both ends** are above `lift_height_m`: the two end points of the tube's axis
  (where the mocap markers sit; a tube resting on the table has them at its
  radius, 0.025 m). A tube lifted by one end, the other left on the table,
  fails, as in the paper;
* it is **aligned with the x axis**: the angle between its axis and +-x (in 3-D,
  so a tube hanging steeply fails too) is at most `align_tolerance_deg`.

Defaults and why: 0.06 m puts the tube's underside 3.5 cm clear of the table
(the paper says only "above the ground by a certain height"); 20 deg is the
rotation tasks' success tolerance; 0.05 m/s and 0.5 rad/s over 0.25 s (5
frames at 20 Hz) are ten times the mocap velocity noise, and far below a tube
falling or rolling away (> 0.2 m/s measured).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np
from adroit_msgs_py.geometry import tube_axis
from adroit_msgs_py.layout import N_CYLINDERS, StateLayout
from adroit_sim_node.joint_servo import JointServo
from adroit_sim_node.model import tendon_jacobian
from adroit_sim_node.settings import SimSettings

from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.algorithm.costs import pickup_demo_cost, pickup_scratch_cost
from adroit_learner_node.algorithm.init_policy import demo_controller
from adroit_learner_node.algorithm.iteration import TrajectoryLearner
from adroit_learner_node.algorithm.lqg import LinearGaussianController
from adroit_learner_node.demo.operator import DEMO_DURATION_S, ScriptedOperator
from adroit_learner_node.demo.replay import load_demo
from adroit_learner_node.tasks.spec import TaskSpec, check_variant
from adroit_msgs_py import layout as layouts

VARIANTS = ("demo", "scratch")

TUBE_HALF_LENGTH_M = 0.125
"""Half the tube's length (adroit_sim_node.scenes.TUBE_LENGTH_M / 2): axis center to each end."""


@dataclass(frozen=True)
class SuccessRule:
    """Thresholds of the success rule (see the module docstring).

    Attributes:
        lift_height_m: both axis end points must end at least this high, m.
        align_tolerance_deg: largest angle between the tube axis and the x axis, deg.
        max_speed_m_s: largest tube speed over the last `frames` frames, m/s.
        max_angular_rad_s: largest tube angular speed over the last `frames` frames, rad/s.
        frames: how many final frames must be stationary.
    """

    lift_height_m: float = 0.06
    align_tolerance_deg: float = 20.0
    max_speed_m_s: float = 0.05
    max_angular_rad_s: float = 0.5
    frames: int = 5

    def __post_init__(self) -> None:
        if not (self.lift_height_m > 0 and 0 < self.align_tolerance_deg <= 90):
            raise ValueError(f"success rule: bad height {self.lift_height_m} or tolerance {self.align_tolerance_deg}")
        if not (self.max_speed_m_s > 0 and self.max_angular_rad_s > 0 and self.frames >= 1):
            raise ValueError("success rule: speeds must be > 0 and frames >= 1")


@dataclass(frozen=True)
class PickupOutcome:
    """What the rule found at the end of one trial.

    Attributes:
        success: all three conditions hold.
        end_heights_m: (2,) heights of the tube's two axis end points, m.
        height_m: the tube center's final height, m.
        align_deg: final angle between the tube axis and the x axis, deg.
        max_speed_m_s / max_angular_rad_s: over the last frames.
        lifted / aligned / stationary: the three conditions.
    """

    success: bool
    end_heights_m: tuple[float, float]
    height_m: float
    align_deg: float
    max_speed_m_s: float
    max_angular_rad_s: float
    lifted: bool
    aligned: bool
    stationary: bool

    def to_dict(self) -> dict:
        return asdict(self)


def tube_ends(pos: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """(..., 2, 3) the tube's axis end points, m, from (..., 3) center and rotation vector."""
    axis = tube_axis(rotvec) * TUBE_HALF_LENGTH_M
    return np.stack([pos + axis, pos - axis], axis=-2)


def x_alignment_deg(rotvec: np.ndarray) -> np.ndarray:
    """(...,) angle between the tube axis and the x axis (either sense), deg."""
    return np.degrees(np.arccos(np.clip(np.abs(tube_axis(rotvec)[..., 0]), 0.0, 1.0)))


def evaluate(states: np.ndarray, layout: StateLayout, rule: SuccessRule = SuccessRule()) -> PickupOutcome:
    """Apply `rule` to one trial's (T+1, dx) states of an object layout."""
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != layout.dim or not layout.has_object:
        raise ValueError(f"states: expected (T+1, {layout.dim}) of an object layout, got {states.shape}")
    final = states[-1]
    pos, rot = final[layout.slice("obj_pos")], final[layout.slice("obj_rot")]
    ends_z = tube_ends(pos, rot)[:, 2]
    tail = states[-rule.frames:]
    speed = float(np.max(np.linalg.norm(tail[:, layout.slice("obj_linvel")], axis=1)))
    spin = float(np.max(np.linalg.norm(tail[:, layout.slice("obj_angvel")], axis=1)))
    align = float(x_alignment_deg(rot))
    lifted = bool(np.all(ends_z >= rule.lift_height_m))
    aligned = align <= rule.align_tolerance_deg
    stationary = speed <= rule.max_speed_m_s and spin <= rule.max_angular_rad_s
    return PickupOutcome(lifted and aligned and stationary, (float(ends_z[0]), float(ends_z[1])),
                         float(pos[2]), align, speed, spin, lifted, aligned, stationary)


def dropped(states: np.ndarray, layout: StateLayout, rule: SuccessRule = SuccessRule()) -> bool:
    """Whether one trial's (T+1, dx) states lift the tube (both ends at `rule.lift_height_m`)
    at some frame and end with it below that height."""
    states = np.asarray(states, dtype=float)
    ends_z = tube_ends(states[:, layout.slice("obj_pos")], states[:, layout.slice("obj_rot")])[..., 2]
    lifted = np.all(ends_z >= rule.lift_height_m, axis=-1)
    return bool(np.any(lifted) and not lifted[-1])


def pickup_figures(layout: StateLayout, rule: SuccessRule = SuccessRule()) -> Callable[[np.ndarray], dict]:
    """Task figures over (N, T+1, dx) states: success rate, drops (`dropped`) and mean final tube height (m)."""
    def figures(states: np.ndarray) -> dict[str, float]:
        outcomes = [evaluate(s, layout, rule) for s in states]
        return {"success_rate": float(np.mean([o.success for o in outcomes])),
                "dropped": int(sum(dropped(s, layout, rule) for s in states)),
                "lift_height_m": float(np.mean([o.height_m for o in outcomes])),
                "min_end_height_m": float(np.mean([min(o.end_heights_m) for o in outcomes]))}
    return figures


PICKUP_HORIZON = 120
"""T of the pickup without a demonstration: 6 s at 20 Hz, the scripted demonstration's length."""
LIFT_TARGET_POS = np.array([0.01, 0.11, 0.12])
"""From-scratch goal of the tube center, m: above its start, 0.12 m up (the paper's lift height),
where the scripted operator's grasp holds it in y."""
GRASP_POSE = ScriptedOperator(0.0).glove(DEMO_DURATION_S)
"""q* of the from-scratch cost (24,), rad: the scripted operator's final glove pose, a grasp."""


DEMO_VARIANCE = 1e-5
"""Exploration variance around the demonstration's valve commands (valve units^2; std 0.003).

The learner's general default (0.01, std 0.1) is three times the demonstration's mean
|u| (0.033): the commands set pressure rates, so open-loop noise integrates, and at
0.01 none of 10 noisy replays lifted the tube; at 1e-5, 3 of 10 did (measured)."""


def learner_config(base=None):
    """The learner configuration for the pickup: `base` (default LearnerConfig()) with `DEMO_VARIANCE`."""
    base = base or LearnerConfig()
    return replace(base, init_policy=replace(base.init_policy, demo_variance=DEMO_VARIANCE))


DEMO_INITS = ("teleop", "commands")
"""How `demo_learner` builds the first controller from a demonstration."""


def teleop_controller(glove: np.ndarray, layout, variance: float, mapping=None):
    """The teleop law of the demonstration as a time-varying linear-Gaussian controller.

    The teleop (paper eq. 2 with its velocity term) is linear in the state before its
    clip to [-1, 1], which the controller applies to every command anyway:

        u_t = g J (q_t - q^c_t + d qdot_t)  =  K x_t + k_t,
        K[:, q] = g J,  K[:, qdot] = g d J,  k_t = -g J q^c_t,

    with the glove trajectory q^c_t (T, 24). Along the demonstrated states its mean is the
    demonstration's commands (the paper's initialization); away from them it keeps the
    operator's corrections, where replaying the commands open-loop does not.
    """
    mapping = mapping or JointServo(tendon_jacobian())
    glove = np.asarray(glove, float)
    if glove.ndim != 2 or glove.shape[1] != mapping.jacobian.shape[1] or not np.all(np.isfinite(glove)):
        raise ValueError(f"glove: expected a finite (T, {mapping.jacobian.shape[1]}) array, got {glove.shape}")
    T, gj = len(glove), mapping.gain * mapping.jacobian
    K = np.zeros((T, N_CYLINDERS, layout.dim))
    K[:, :, layout.slice("q")] = gj
    K[:, :, layout.slice("qdot")] = mapping.damping_s * gj
    k = -np.einsum("ij,tj->ti", gj, glove)
    cov = np.broadcast_to(variance * np.eye(N_CYLINDERS), (T, N_CYLINDERS, N_CYLINDERS)).copy()
    return LinearGaussianController.from_covariance(K, k, cov)


def demo_learner(config, task, demo, init: str = "teleop"):
    """A `TrajectoryLearner` whose first controller comes from the demonstration, trimmed to
    the task's horizon, with covariance ``demo_variance`` I:

    * ``teleop`` (default, when the demonstration has its glove trajectory): the teleop law
      that produced it (`teleop_controller`). Its replay keeps the operator's feedback: at
      -27 and -45 deg it lifted the tube in 30 and 26 of 40 trials of its +-9 deg cell,
      against 3 and 0 for the open-loop commands (docs/demonstrations.md);
    * ``commands``: the demonstration's control trajectory (paper 7.4, `demo_controller`),
      also used when the demonstration has no glove trajectory.
    """
    if init not in DEMO_INITS:
        raise ValueError(f"init: expected one of {DEMO_INITS}, got {init!r}")
    if init == "teleop" and demo.glove is not None:
        initial = teleop_controller(np.asarray(demo.glove)[:task.horizon], task.layout,
                                    config.init_policy.demo_variance)
    else:
        initial = demo_controller(np.asarray(demo.u)[:task.horizon], task.layout.dim, config.init_policy)
    return TrajectoryLearner(config, task.cost, task.horizon, task.layout.dim, N_CYLINDERS, initial=initial)


def pickup(variant: str = "demo", demo=None, horizon: int | None = None) -> TaskSpec:
    """The pickup task `variant`.

    Args:
        variant: "demo" or "scratch" (see the module docstring).
        demo: a `DemoTrajectory` or a recording path; required for "demo", and for
            "scratch" it sets the tube heading and horizon if given.
        horizon: T (default: the demonstration's, else `PICKUP_HORIZON`).
    """
    check_variant("pickup", variant, VARIANTS)
    if isinstance(demo, (str, bytes)) or hasattr(demo, "__fspath__"):
        demo = load_demo(demo)
    if variant == "demo" and demo is None:
        raise ValueError("pickup demo: a demonstration is required (adroit learn pickup --demo FILE)")
    lay = layouts.HAND_OBJECT
    T = horizon or (demo.T if demo is not None else PICKUP_HORIZON)
    heading = demo.heading if demo is not None else 0.0
    if variant == "demo":
        cost = pickup_demo_cost(lay, demo.trimmed(T).q_hat)
    else:
        cost = pickup_scratch_cost(lay, GRASP_POSE, LIFT_TARGET_POS, np.zeros(3))
    return TaskSpec("pickup", variant, SimSettings(scene="pickup", heading_rad=heading), lay, T, cost,
                    pickup_figures(lay),
                    "lift_height_m")
