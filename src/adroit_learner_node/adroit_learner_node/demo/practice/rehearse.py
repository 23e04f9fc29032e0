"""The rehearsal harness: strategies played at headings on one in-process driver, and scored.

A rollout plays a strategy through the teleop mapping as `operator.demonstrate` does (or
replays its demonstration's valve commands open-loop) and is scored as

    5 [success] - min(alignment error, 90 deg) / 20 deg
      + (min end height + min(max center height - 0.025, 0.1) / 2) / 0.06 - 0.5 [not stationary],

success dominating, and without it lifting and aligning the tube still counting.
"""

from __future__ import annotations

import math

import numpy as np
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_sim_node.driver import SimulationUnstable
from adroit_sim_node.joint_servo import JointServo
from adroit_sim_node.model import tendon_jacobian

from adroit_learner_node.demo.library import Floor
from adroit_learner_node.demo.operator import (
    ScriptedOperator,
    pickup_settings,
    play_demonstration,
)
from adroit_learner_node.demo.replay import replay_policy
from adroit_learner_node.demo.strategy import Strategy
from adroit_learner_node.demo.trajectory import DemoTrajectory
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.sample_source import EpisodeRequest
from adroit_learner_node.tasks import pickup

RESTING_HEIGHT_M = 0.025
"""Height of the tube's center lying on the table (its radius)."""


class Rehearsal:
    """Plays strategies at headings on one in-process driver and scores them.

    The driver and its resets are an `InProcessSampleSource`'s; a strategy is played by
    `operator.play_demonstration` (as `demonstrate` plays it) and its demonstration is
    replayed open-loop by the source itself (as the generalization study evaluates it).
    """

    def __init__(self, held: bool = False):

        self.source = InProcessSampleSource(pickup_settings(0.0), HAND_OBJECT)
        self.mapping = JointServo(tendon_jacobian())
        self.held = held
        self._scored: dict[tuple, tuple | None] = {}
        """The teleop rollouts of the last `score` (and the `successes` since), by (strategy, heading,
        seed, noise)."""

    @staticmethod
    def request(heading_deg: float, init_seed: int, init_noise: float):
        """The episode request of a rollout: no exploration noise, the given initial state."""

        return EpisodeRequest(0, 0.0, init_seed, init_noise, math.radians(heading_deg))

    def demonstration(self, strategy: Strategy, heading_deg: float, init_seed: int = 0,
                      init_noise: float = 0.0) -> DemoTrajectory | None:
        """The strategy's demonstration at the heading; None if the physics diverged."""

        request = self.request(heading_deg, init_seed, init_noise)
        self.source.reset(request)
        operator = ScriptedOperator(request.heading_rad, strategy=strategy)
        try:
            return play_demonstration(self.source.driver, operator, self.mapping, request.heading_rad)
        except SimulationUnstable:
            return None

    def play(self, strategy: Strategy, heading_deg: float, init_seed: int = 0,
             init_noise: float = 0.0) -> tuple[pickup.PickupOutcome, float] | None:
        """(outcome, highest center height in m) of one rollout; None if the physics diverged."""
        demo = self.demonstration(strategy, heading_deg, init_seed, init_noise)
        return None if demo is None else outcome_of(demo.x)

    def replay(self, demo: DemoTrajectory, heading_deg: float, init_seed: int = 0,
               init_noise: float = 0.0) -> tuple[pickup.PickupOutcome, float] | None:
        """`play`'s result for `demo`'s valve commands sent open-loop (`replay_policy`)."""

        try:
            sample = self.source.run(replay_policy(demo), self.request(heading_deg, init_seed, init_noise))
        except SimulationUnstable:
            return None
        return outcome_of(sample.states)

    def score(self, strategy: Strategy, heading_deg: float, offsets=(0.0,), noise: float = 0.0,
              seeds=(0,), replay: bool = False) -> float:
        """The mean rollout score over `heading_deg + offsets` x `seeds` (module docstring); with
        `replay`, of the demonstration at the heading and its open-loop replays there."""
        if not replay:
            played = [((strategy, heading_deg + o, seed, noise), self.play(strategy, heading_deg + o, seed, noise))
                      for o in offsets for seed in seeds]
            self._scored = dict(played)
            return float(np.mean([rollout_score(result, self.held) for _, result in played]))
        demo = self.demonstration(strategy, heading_deg)
        if demo is None:
            return rollout_score(None)
        return float(np.mean([rollout_score(outcome_of(demo.x), self.held)] + [
            rollout_score(self.replay(demo, heading_deg + o, seed, noise), self.held)
            for o in offsets for seed in seeds]))

    def successes(self, strategy: Strategy, heading_deg: float, floor: Floor) -> int:
        """Rollouts of `floor` at `heading_deg` (under the teleop) in which `strategy` succeeds; a
        rollout whose physics diverged fails. Those played since the last `score` (and by it) are not
        played again."""
        count = 0
        for heading, seed in floor.rollouts(heading_deg):
            key = (strategy, heading, seed, floor.noise)
            if key not in self._scored:
                self._scored[key] = self.play(strategy, heading, seed, floor.noise)
            result = self._scored[key]
            count += result is not None and bool(result[0].success)
        return count


def outcome_of(states: np.ndarray) -> tuple[pickup.PickupOutcome, float]:
    """The success rule's outcome of (T+1, 100) states, and the tube center's highest height, m."""
    states = np.asarray(states)
    return pickup.evaluate(states, HAND_OBJECT), float(states[:, HAND_OBJECT.slice("obj_pos")][:, 2].max())


def rollout_score(result: tuple[pickup.PickupOutcome, float] | None, held: bool = False) -> float:
    """Score of one rollout (module docstring); -10 for diverged physics.

    With `held`, the alignment counts only as far as the tube is held up: its error is
    blended toward 90 deg as the lower end's final height falls from the rule's lift height
    to resting, so a tube swept square to x and left on the table scores as one not turned.
    """
    if result is None:
        return -10.0
    outcome, z_max = result
    low = min(outcome.end_heights_m)
    align = min(outcome.align_deg, 90.0)
    if held:
        frac = float(np.clip((low - RESTING_HEIGHT_M) / (pickup.SuccessRule().lift_height_m - RESTING_HEIGHT_M),
                             0.0, 1.0))
        align = frac * align + (1.0 - frac) * 90.0
    height = low + 0.5 * min(z_max - RESTING_HEIGHT_M, 0.1)
    return 5.0 * outcome.success - align / 20.0 + height / 0.06 - 0.5 * (not outcome.stationary)
