"""Practice: search a scripted-operator `Strategy` for one tube heading.

    python -m adroit_learner_node.demo.practice --heading -45 [--budget 600] [--offsets -6 0 6]
        [--noise 0.01 --seeds 1] [--turn 0.69] [--seed S]

How the strategies of `operator.PRACTISED` were found. A (1+1) evolution
strategy: from the best of the starting strategies (`FRONT`, `TURNED` and any
already in `STRATEGIES`; with ``--turn``, also each of them grasping with the
wrist at a limit and turning by that much while lifting), each candidate changes every parameter with
probability 0.4 by a Gaussian step of its own scale (`STEP`), doubled in 15 % of
the candidates and halved once a success is found, and is kept when it scores
higher. A candidate is played open-loop through the teleop mapping on one
in-process MuJoCo driver (as `demonstrate` does), at the heading plus each of
`offsets` and from each initial-state noise seed of `seeds` (noise fraction
`noise`, as the evaluations use), and scored per rollout as

    5 [success] - min(alignment error, 90 deg) / 20 deg
      + (min end height + min(max centre height - 0.025, 0.1) / 2) / 0.06 - 0.5 [not stationary],

averaged over the rollouts: success dominates, and without it lifting and
aligning the tube still count. With ``replay`` the offsets and seeds score the
open-loop replay of the demonstration's valve commands instead (what the
generalisation study evaluates as figure 12a and what its learner starts from),
and the demonstration itself at the heading is one more rollout. It stops after `budget` candidates, or after half
of them once the score exceeds 5.5. Like a person practising, it uses the sim
to learn a strategy; the operator that plays it later sees only the heading.
Contact makes the outcome sensitive to the last digits of the parameters, so a
re-run finds a strategy of the same kind, not the same numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT, JOINT_LIMITS
from adroit_learner_node import pickup
from adroit_learner_node.demo.operator import (FRONT, STRATEGIES, TURNED, DemoTrajectory, ScriptedOperator,
                                               Strategy, pickup_sim_params, play_demonstration)

STEP = dict(wrist_dev=0.15, thumb_opp=0.2, thumb_flex=0.2, thumb_j1=0.15, thumb_j0=0.15, thumb_s=0.4,
            curl_mcp=0.2, curl_pip=0.2, curl_start_s=0.4, curl_s=0.3, wrist_flex=0.15, spread=0.1, lift=0.15,
            lift_start_s=0.3, lift_s=0.3, turn=0.15, turn_start_s=0.3, turn_s=0.3,
            lf_cup=0.2)
"""Mutation scale of each `Strategy` parameter (rad or s)."""
BOUNDS = dict(wrist_dev=JOINT_LIMITS["WRJ1"], thumb_opp=JOINT_LIMITS["THJ4"], thumb_flex=JOINT_LIMITS["THJ3"],
              thumb_j1=JOINT_LIMITS["THJ1"], thumb_j0=JOINT_LIMITS["THJ0"], thumb_s=(0.3, 3.0),
              curl_mcp=JOINT_LIMITS["FFJ2"], curl_pip=JOINT_LIMITS["FFJ1"], curl_start_s=(0.0, 3.0),
              curl_s=(0.2, 2.5), wrist_flex=JOINT_LIMITS["WRJ0"], spread=(-0.3, 0.3), lift=JOINT_LIMITS["WRJ0"],
              lift_start_s=(2.5, 4.0), lift_s=(0.5, 2.0),
              turn=(JOINT_LIMITS["WRJ1"][0] - JOINT_LIMITS["WRJ1"][1], JOINT_LIMITS["WRJ1"][1] - JOINT_LIMITS["WRJ1"][0]),
              turn_start_s=(2.0, 4.5), turn_s=(0.3, 2.0), lf_cup=JOINT_LIMITS["LFJ4"])
"""Range of each parameter: joint limits for angles; the lift and the turn end by 5 s (the demo
lasts 6 s), and the wrist's target after the turn stays within WRJ1's limits."""
RESTING_HEIGHT_M = 0.025
"""Height of the tube's centre lying on the table (its radius)."""


class Rehearsal:
    """Plays strategies at headings on one in-process driver and scores them.

    The driver and its resets are an `InProcessSampleSource`'s; a strategy is played by
    `operator.play_demonstration` (as `demonstrate` plays it) and its demonstration is
    replayed open-loop by the source itself (as the generalisation study evaluates it).
    """

    def __init__(self):
        from adroit_learner_node.inprocess import InProcessSampleSource
        from adroit_policy_node.teleop import TeleopMapping
        from adroit_sim_node.model import tendon_jacobian

        self.source = InProcessSampleSource(pickup_sim_params(0.0), HAND_OBJECT)
        self.mapping = TeleopMapping(tendon_jacobian())

    @staticmethod
    def request(heading_deg: float, init_seed: int, init_noise: float):
        """The episode request of a rollout: no exploration noise, the given initial state."""
        from adroit_learner_node.sample_source import EpisodeRequest

        return EpisodeRequest(0, 0.0, init_seed, init_noise, math.radians(heading_deg))

    def demonstration(self, strategy: Strategy, heading_deg: float, init_seed: int = 0,
                      init_noise: float = 0.0) -> DemoTrajectory | None:
        """The strategy's demonstration at the heading; None if the physics diverged."""
        from adroit_learner_node.inprocess import sim_parameter_values
        from adroit_sim_node import node_params
        from adroit_sim_node.driver import SimulationUnstable

        request = self.request(heading_deg, init_seed, init_noise)
        values = sim_parameter_values(self.source.sim_params, request)
        self.source.driver.reset(node_params.initial_state(values, draw=0))
        operator = ScriptedOperator(request.object_yaw_rad, strategy=strategy)
        try:
            return play_demonstration(self.source.driver, operator, self.mapping, request.object_yaw_rad)
        except SimulationUnstable:
            return None

    def play(self, strategy: Strategy, heading_deg: float, init_seed: int = 0,
             init_noise: float = 0.0) -> tuple[pickup.PickupOutcome, float] | None:
        """(outcome, highest centre height in m) of one rollout; None if the physics diverged."""
        demo = self.demonstration(strategy, heading_deg, init_seed, init_noise)
        return None if demo is None else outcome_of(demo.x)

    def replay(self, demo: DemoTrajectory, heading_deg: float, init_seed: int = 0,
               init_noise: float = 0.0) -> tuple[pickup.PickupOutcome, float] | None:
        """`play`'s result for `demo`'s valve commands sent open-loop (`replay_policy`)."""
        from adroit_learner_node.demo.replay import replay_policy
        from adroit_sim_node.driver import SimulationUnstable

        try:
            sample = self.source.run(replay_policy(demo), self.request(heading_deg, init_seed, init_noise))
        except SimulationUnstable:
            return None
        return outcome_of(sample.states)

    def score(self, strategy: Strategy, heading_deg: float, offsets=(0.0,), noise: float = 0.0,
              seeds=(0,), replay: bool = False) -> float:
        """The mean rollout score over `heading_deg + offsets` x `seeds` (module docstring)."""
        if not replay:
            return float(np.mean([rollout_score(self.play(strategy, heading_deg + o, seed, noise))
                                  for o in offsets for seed in seeds]))
        demo = self.demonstration(strategy, heading_deg)
        if demo is None:
            return rollout_score(None)
        return float(np.mean([rollout_score(outcome_of(demo.x))] + [
            rollout_score(self.replay(demo, heading_deg + o, seed, noise)) for o in offsets for seed in seeds]))


def outcome_of(states: np.ndarray) -> tuple[pickup.PickupOutcome, float]:
    """The success rule's outcome of (T+1, 100) states, and the tube centre's highest height, m."""
    states = np.asarray(states)
    return pickup.evaluate(states, HAND_OBJECT), float(states[:, HAND_OBJECT.slice("obj_pos")][:, 2].max())


def rollout_score(result: tuple[pickup.PickupOutcome, float] | None) -> float:
    """Score of one rollout (module docstring); -10 for diverged physics."""
    if result is None:
        return -10.0
    outcome, z_max = result
    height = min(outcome.end_heights_m) + 0.5 * min(z_max - RESTING_HEIGHT_M, 0.1)
    return (5.0 * outcome.success - min(outcome.align_deg, 90.0) / 20.0 + height / 0.06
            - 0.5 * (not outcome.stationary))


def mutate(strategy: Strategy, rng: np.random.Generator, scale: float) -> Strategy:
    values = {}
    for name, value in dataclasses.asdict(strategy).items():
        if rng.random() < 0.4:
            value += scale * STEP[name] * rng.normal()
        values[name] = float(np.clip(value, *BOUNDS[name]))
    values["lift_s"] = min(values["lift_s"], 5.0 - values["lift_start_s"])
    values["turn_s"] = max(BOUNDS["turn_s"][0], min(values["turn_s"], 5.0 - values["turn_start_s"]))
    values["turn_start_s"] = min(values["turn_start_s"], 5.0 - values["turn_s"])
    lo, hi = JOINT_LIMITS["WRJ1"]
    values["turn"] = float(np.clip(values["turn"], lo - values["wrist_dev"], hi - values["wrist_dev"]))
    return Strategy(**values)


def turned_starts(strategies, turn: float) -> list[Strategy]:
    """Each strategy with the wrist at the WRJ1 limit opposite `turn` (rad), turning by `turn`
    during the lift: the hand grasps the tube turned as far as it can and turns it toward x."""
    lo, hi = JOINT_LIMITS["WRJ1"]
    dev = lo if turn > 0 else hi
    turn = float(np.clip(turn, lo - dev, hi - dev))
    return [dataclasses.replace(s, wrist_dev=dev, turn=turn, turn_start_s=s.lift_start_s,
                                turn_s=max(BOUNDS["turn_s"][0], min(s.lift_s, 5.0 - s.lift_start_s)))
            for s in strategies]


def practise(heading_deg: float, budget: int = 600, offsets=(0.0,), noise: float = 0.0, seeds=(0,),
             replay: bool = False, seed: int | None = None, report=print,
             turn: float | None = None) -> tuple[Strategy, float]:
    """The best strategy found for `heading_deg` and its score (> 5: it succeeds in every rollout).

    With `turn` (rad), the starts also include every known strategy turned by it (`turned_starts`).
    """
    rng = np.random.default_rng(int(abs(heading_deg) * 10) + 1 if seed is None else seed)
    rehearsal = Rehearsal()
    starts = [FRONT, TURNED] + [s for _, s in STRATEGIES if s not in (FRONT, TURNED)]
    if turn is not None:
        starts += turned_starts(starts, turn)
    def score(strategy: Strategy) -> float:
        return rehearsal.score(strategy, heading_deg, offsets, noise, seeds, replay)

    best, best_score = max(((s, score(s)) for s in starts), key=lambda p: p[1])
    report(f"start: score {best_score:.2f}")
    for n in range(1, budget + 1):
        scale = (0.5 if best_score > 5.0 else 1.0) * (2.0 if rng.random() < 0.15 else 1.0)
        candidate = mutate(best, rng, scale)
        value = score(candidate)
        if value > best_score:
            best, best_score = candidate, value
            report(f"candidate {n}: score {value:.2f}")
        if best_score > 5.5 and n > budget // 2:
            break
    return best, best_score


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--heading", type=float, required=True, help="tube heading, deg")
    parser.add_argument("--budget", type=int, default=600, help="candidates to try")
    parser.add_argument("--offsets", type=float, nargs="+", default=[0.0], help="deg around the heading to score")
    parser.add_argument("--noise", type=float, default=0.0, help="initial-state noise fraction of the rollouts")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="initial-state seeds of the rollouts")
    parser.add_argument("--turn", type=float, default=None,
                        help="also start from every known strategy turning the wrist by this much (rad) "
                             "while lifting, from the WRJ1 limit opposite the turn")
    parser.add_argument("--seed", type=int, default=None, help="seed of the search (default: from the heading)")
    parser.add_argument("--replay", action="store_true",
                        help="score the open-loop replay of the demonstration at the offsets and seeds")
    args = parser.parse_args(argv)
    strategy, score = practise(args.heading, args.budget, tuple(args.offsets), args.noise, tuple(args.seeds),
                               args.replay, args.seed, turn=args.turn)
    print(f"heading {args.heading:g} deg: score {score:.2f} ({'succeeds' if score > 5 else 'fails'})")
    print(repr(strategy))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
