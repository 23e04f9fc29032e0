"""The scripted operator: a stand-in for a person wearing a data glove, for the tube pickup.

A person sees the tube lying on the table and moves their hand; the glove
reports their joint angles q^c(t), and the teleop mapping (paper eq. 2,
`adroit_sim_node.joint_servo.JointServo`) turns them into valve commands. This
operator plays the human strategy of the paper's figure 10 as glove angles over
time. It reads only what a person could see: the tube's initial heading on the
table (one angle). It does not see forces, pressures or the tube's later motion,
so, like a person, it can fail.

The strategy, in phases (times in s, see `Strategy`):

1. align: the wrist deviates toward the tube (WRJ1) and the thumb swings under
   the palm and down to the table on the near side of the tube (THJ4, THJ3),
   where it becomes the pivot the tube is rolled against;
2. curl: the fingers flex (J2, J1; DIPs follow by their coupling) from beyond
   the tube, dig under it (finger-table contact is off, as in the paper) and
   roll it toward the thumb and palm, which squares it up with the knuckle line;
   the wrist flexes a little (WRJ0 > 0) to keep the palm over it;
3. squeeze: the targets lie inside the tube, so the teleop's integral action
   keeps raising the tendon forces: thumb and fingers squeeze;
4. lift: the wrist extends (WRJ0 < 0) and the tube comes up;
5. turn (some strategies): while lifting, the wrist's deviation (WRJ1) turns the
   palm, and the tube it holds, toward x. The knuckle line can only face -32 deg
   to +3.5 deg (WRJ1's range), so a tube turned further is grasped at an angle
   and turned after the grasp: the reorientation of the paper's figure 10;
6. regrasp (some strategies): the first curl only moves the tube (the paper's
   "auxiliary finger motions to reposition the rod"); the fingers reopen and the
   thumb moves to new targets while the wrist turns back (`turn`), then the
   fingers close again and the wrist turns the tube toward x while lifting
   (`turn2`): the wrist's range is used twice, a ratchet;
7. roll (some strategies): once the tube is up, the index finger curls further and the
   little finger opens (or the other way), and the tube turns in the hand about the palm
   normal, toward x, past where the wrist's limit leaves it.

The strategies a person has practiced are data: the strategy library
(``demo/data/strategies.yaml``, read by `demo.library`), one entry per practiced heading,
each with its parameters, the ``adroit practice`` command that found it and the success
floor its test holds it to. `FRONT` (the `Strategy` defaults) is the one at 0 deg and
`TURNED` the one at 15 deg; a heading gets the strategy practiced nearest to it, a tube
having no front (89 deg is 8 deg from 81 and 10 from -81). Between and beyond them the tube
is often lifted but not square to x, or knocked away: measured, not hidden (docs/demonstrations.md).

`demonstrate()` runs the operator through the teleop mapping on an in-process
driver, exactly as the lockstep graph does, and returns a `DemoTrajectory`
on the 20 Hz grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from adroit_msgs_py.geometry import heading_distance_deg
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_sim_node.joint_servo import JointServo
from adroit_sim_node.model import tendon_jacobian
from adroit_sim_node.scenes import hand_pose
from adroit_sim_node.settings import SimSettings, open_driver

from adroit_learner_node.demo.library import LIBRARY_PATH, LibraryEntry, load_library
from adroit_learner_node.demo.strategy import DEMO_DURATION_S, Strategy
from adroit_learner_node.demo.trajectory import DemoTrajectory
from adroit_learner_node.sample_source import EpisodeRequest

FINGERS = ("FF", "MF", "RF", "LF")
SPREAD_SIGN = {"FF": -1.0, "MF": -0.3, "RF": 0.3, "LF": 1.0}
"""Abduction (J3) per finger for a positive `Strategy.spread`: fingers fan out."""
GAIT_RANK = {"FF": -1.0, "MF": -1.0 / 3.0, "RF": 1.0 / 3.0, "LF": 1.0}
"""Each finger's place across the palm, index to little finger, for `Strategy.gait_tilt` and
`Strategy.gait_stagger_s`."""

LIBRARY: tuple[LibraryEntry, ...] = load_library(LIBRARY_PATH)
"""The strategy library the operator plays, by heading (`demo.library`)."""
STRATEGIES: tuple[tuple[float, Strategy], ...] = tuple((e.heading_deg, e.strategy) for e in LIBRARY)
"""(heading in deg a strategy was practiced at, strategy), by heading."""
FRONT = Strategy()
"""Tube roughly square to the knuckles: thumb first, then a full curl (the library's entry at 0 deg)."""
TURNED = dict(STRATEGIES)[15.0]
"""Tube turned counter-clockwise: wrist turned toward it, thumb and curl later (the library's entry
at 15 deg)."""


def strategy_for(heading_rad: float) -> Strategy:
    """The strategy a person would choose on seeing the tube at this heading: the one they
    practiced at the nearest heading, the tube having no front (`heading_distance_deg`;
    ties: the lower heading)."""
    deg = math.degrees(heading_rad)
    return min(STRATEGIES, key=lambda entry: (heading_distance_deg(entry[0], deg), entry[0]))[1]


def _ramp(t: float, start: float, duration: float) -> float:
    """0 before `start`, 1 after `start + duration`, linear between."""
    return float(np.clip((t - start) / duration, 0.0, 1.0)) if duration > 0 else float(t >= start)


@dataclass(frozen=True)
class ScriptedOperator:
    """Glove angles over time for a pickup of a tube seen at `heading_rad`.

    Attributes:
        heading_rad: the tube's initial heading as the person sees it, rad.
        strategy: how to pick it up (default: `strategy_for` the heading).
        duration_s: length of the demonstration, s.
    """

    heading_rad: float
    strategy: Strategy | None = None
    duration_s: float = DEMO_DURATION_S

    def __post_init__(self) -> None:
        if self.strategy is None:
            object.__setattr__(self, "strategy", strategy_for(self.heading_rad))

    @property
    def steps(self) -> int:
        """T, control periods of the demonstration."""
        return int(round(self.duration_s / CONTROL_PERIOD_S))

    def glove_at_step(self, k: int) -> np.ndarray:
        """(24,) glove joint angles for frame k of the demonstration (t = k * CONTROL_PERIOD_S), rad.

        The in-process demonstration and the lockstep operator node both take the
        script time of a frame from here, so they play bit-identical angles.
        """
        return self.glove(k * CONTROL_PERIOD_S)

    def glove(self, t_s: float) -> np.ndarray:
        """(24,) glove joint angles q^c at `t_s` seconds after the start, rad."""
        s = self.strategy
        thumb = _ramp(t_s, 0.0, s.thumb_s)
        curl = _ramp(t_s, s.curl_start_s, s.curl_s)
        lift = _ramp(t_s, s.lift_start_s, s.lift_s)
        early = _ramp(t_s, 0.0, 1.0)
        turn = _ramp(t_s, s.turn_start_s, s.turn_s)
        reopen = _ramp(t_s, s.regrasp_start_s, s.regrasp_s)
        turn2 = _ramp(t_s, s.turn2_start_s, s.turn2_s)
        roll = s.roll * _ramp(t_s, s.roll_start_s, s.roll_s)

        def fingers(first: float, reopened: float, closed: float, close: float) -> float:
            return (first * (1 - reopen) + reopened * reopen) * (1 - close) + closed * close

        angles = {"WRJ1": s.wrist_dev * early + s.turn * turn + s.turn2 * turn2,
                  "WRJ0": s.wrist_flex * curl * (1 - lift) + s.lift * lift,
                  "THJ4": s.thumb_opp * thumb * (1 - reopen) + s.thumb2_opp * reopen,
                  "THJ3": s.thumb_flex * thumb * (1 - reopen) + s.thumb2_flex * reopen,
                  "THJ1": s.thumb_j1 * thumb, "THJ0": s.thumb_j0 * thumb, "LFJ4": s.lf_cup * thumb}
        for f in FINGERS:
            tilt, stagger = s.gait_tilt * GAIT_RANK[f], s.gait_stagger_s * GAIT_RANK[f]
            curl_f = _ramp(t_s, s.curl_start_s + stagger, s.curl_s)
            close_f = _ramp(t_s, s.close_start_s + stagger, s.close_s)
            rolled = roll * GAIT_RANK[f]
            angles[f"{f}J2"] = fingers((s.curl_mcp + tilt) * curl_f, s.open_mcp, s.close_mcp + tilt, close_f) + rolled
            angles[f"{f}J1"] = fingers((s.curl_pip + tilt) * curl_f, s.open_pip, s.close_pip + tilt, close_f) + rolled
            angles[f"{f}J3"] = s.spread * SPREAD_SIGN[f] * early
        return hand_pose(**angles)


def pickup_settings(heading_rad: float) -> SimSettings:
    """The simulated hand's settings of the pickup scene with the tube at `heading_rad`."""
    return SimSettings(scene="pickup", heading_rad=float(heading_rad))


def demonstrate(heading_rad: float, operator: ScriptedOperator | None = None,
                sim: SimSettings | None = None, init_seed: int = 0,
                init_noise_fraction: float = 0.0) -> DemoTrajectory:
    """The scripted operator's demonstration on an in-process MuJoCo driver.

    Step k: the hand's frame x_k, the teleop command u_k = teleop(q_k, q^c(t_k), qdot_k)
    held for one control period, as the lockstep graph (sim + teleop + operator) runs it.
    The driver is reset to draw 0 of `init_seed` (initial state and sensor noise), as the
    sim node's first reset after its ``initial_state.*`` parameters are set, so a lockstep
    recording (`record_scripted`) of the same heading and seed gives the same trajectory.
    `sim` replaces the pickup scene's default settings (`pickup_settings`).
    """
    operator = operator or ScriptedOperator(heading_rad)
    request = EpisodeRequest(0, 0.0, init_seed, init_noise_fraction, heading_rad)
    sim = request.sim_settings(sim or pickup_settings(heading_rad))
    driver = open_driver(sim)
    driver.reset(sim.initial_state(draw=0))
    try:
        return play_demonstration(driver, operator, JointServo(tendon_jacobian()), heading_rad)
    finally:
        driver.deactivate()


def play_demonstration(driver, operator: ScriptedOperator, mapping, heading_rad: float) -> DemoTrajectory:
    """`operator` played through the teleop `mapping` on an active `driver`, from the state
    it was reset to: step k records the frame x_k and the glove angles q^c(t_k), and holds
    u_k = mapping(q_k, q^c(t_k), qdot_k) for one control period. `SimulationUnstable`
    propagates."""
    steps = round(CONTROL_PERIOD_S / driver.physics_dt_s)
    xs, us, gloves = [], [], []
    reading = driver.read()
    for k in range(operator.steps + 1):
        xs.append(reading.state(HAND_OBJECT))
        gloves.append(operator.glove_at_step(k))
        if k == operator.steps:
            break
        us.append(mapping.command(reading.q, gloves[-1], reading.qdot))
        driver.write(us[-1])
        driver.step(steps)
        reading = driver.read()
    x = np.array(xs)
    return DemoTrajectory(x=x, u=np.array(us), q_hat=x[:, HAND_OBJECT.slice("q")].copy(),
                          dt=CONTROL_PERIOD_S, heading=float(heading_rad), glove=np.array(gloves))
