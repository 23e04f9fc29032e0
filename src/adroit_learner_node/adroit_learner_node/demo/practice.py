"""Practice: search a scripted-operator `Strategy` for one tube heading.

    python -m adroit_learner_node.demo.practice --heading -45 [--budget 600] [--offsets -6 0 6]
        [--noise 0.01 --seeds 1] [--turn 0.69] [--seed S] [--method cma --popsize 16 --sigma 1]
        [--start best.json] [--out best.json]
    python -m adroit_learner_node.demo.practice --heading 63 --method cell [--params turn2 ...]
        [--study-seed 3] [--workers 2] [--start F.json] [--out F.json]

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

With ``--method cma`` the search is CMA-ES instead (`cma_search`): ``--budget``
generations of ``--popsize`` candidates drawn around a mean with an adapted
covariance, in units of `STEP`. Where no candidate lifts the tube the scores
differ only a little (how far the tube was raised or turned), and the (1+1)
search's steps seldom leave that plateau; the population ranks those small
differences. ``--out`` writes the best strategy as JSON, at each new best (so a stopped
search keeps what it found), and ``--start`` begins a search from such a file, so a search can
go on in stages.

With ``--method cell`` the search is a coordinate search scored by that measure itself
(`coordinate_search`, `cell_scorer`): for each parameter of ``--params`` in turn (default: all),
the candidates move it by ``--steps`` times its `STEP` (-1, -0.5, 0.5, 1), each is scored by
its teleop law's success over the study condition's cell of ``--heading`` (100 trials as the
study's, on study seed ``--study-seed``), and the best candidate replaces the current strategy
if it succeeds more often, there and on the cell trials of study seed ``--confirm-seed`` (4;
``--no-confirm``: on the search's trials alone); ``--budget`` passes over the parameters. A
candidate that plays exactly as the current strategy (`plays_alike`: a roll's timing while the
roll is 0) is not scored. The
confirmation is there because the best of some 70 candidates on the same 100 trials is partly
the luckiest on them: at -81 deg a pass without it went from 74 to 83 % on seed 3, and the result
succeeded in 81 / 80 / 78 % of the cells of seeds 0 / 1 / 2 against the practised strategy's
80 / 79 / 79 % (docs/pickup.md, fifteenth round). Each candidate costs 100
closed-loop trials (about 30 s on one core, ``--workers`` share them), so this search refines a
strategy found by the others rather than finding one. Score it on a study seed that no reported
study uses (3, the default here) and measure the result with ``--cell`` on the studies' seeds:
searching on a study's own cell trials would fit that study's evaluation.

With ``--cell DIR`` it searches nothing: it measures a strategy (``--start``, else the practised
one the operator plays) as the generalisation study would, at the study condition of
``--heading`` (`generalize.study.measure_cell`: the demonstration, its teleop law over the
condition's cell trials of study seed ``--study-seed``, 100 as the study's default or ``--trials``, and with ``--learn`` the local
policy learned from it), printing the success by sixth of the cell and writing ``DIR/cell.json``.
That is what decides whether a strategy is kept: the search's rollouts are a few headings, the
cell is where the study uses the strategy.

Every `Strategy` parameter is searched, the regrasp's too (`Strategy.regrasp_start_s`
and after it): from a strategy without one (its start at the demo's end), a step that
moves the start earlier adds one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT, JOINT_LIMITS
from adroit_learner_node import pickup
from adroit_learner_node.demo.operator import (DEMO_DURATION_S, FRONT, REGRASP_FIELDS, STRATEGIES, TURNED,
                                               DemoTrajectory, ScriptedOperator, Strategy, pickup_sim_params,
                                               play_demonstration)

STEP = dict(wrist_dev=0.15, thumb_opp=0.2, thumb_flex=0.2, thumb_j1=0.15, thumb_j0=0.15, thumb_s=0.4,
            curl_mcp=0.2, curl_pip=0.2, curl_start_s=0.4, curl_s=0.3, wrist_flex=0.15, spread=0.1, lift=0.15,
            lift_start_s=0.3, lift_s=0.3, turn=0.15, turn_start_s=0.3, turn_s=0.3,
            lf_cup=0.2, regrasp_start_s=0.3, regrasp_s=0.2, open_mcp=0.2, open_pip=0.2, thumb2_opp=0.2,
            thumb2_flex=0.2, close_start_s=0.3, close_s=0.2, close_mcp=0.2, close_pip=0.2, turn2=0.15,
            turn2_start_s=0.3, turn2_s=0.2, gait_tilt=0.15, gait_stagger_s=0.25, roll=0.15, roll_start_s=0.3,
            roll_s=0.2)
"""Mutation scale of each `Strategy` parameter (rad or s)."""
BOUNDS = dict(wrist_dev=JOINT_LIMITS["WRJ1"], thumb_opp=JOINT_LIMITS["THJ4"], thumb_flex=JOINT_LIMITS["THJ3"],
              thumb_j1=JOINT_LIMITS["THJ1"], thumb_j0=JOINT_LIMITS["THJ0"], thumb_s=(0.3, 3.0),
              curl_mcp=JOINT_LIMITS["FFJ2"], curl_pip=JOINT_LIMITS["FFJ1"], curl_start_s=(0.0, 3.0),
              curl_s=(0.2, 2.5), wrist_flex=JOINT_LIMITS["WRJ0"], spread=(-0.3, 0.3), lift=JOINT_LIMITS["WRJ0"],
              lift_start_s=(2.5, 4.0), lift_s=(0.5, 2.0),
              turn=(JOINT_LIMITS["WRJ1"][0] - JOINT_LIMITS["WRJ1"][1], JOINT_LIMITS["WRJ1"][1] - JOINT_LIMITS["WRJ1"][0]),
              turn_start_s=(2.0, 4.5), turn_s=(0.3, 2.0), lf_cup=JOINT_LIMITS["LFJ4"],
              regrasp_start_s=(1.0, DEMO_DURATION_S), regrasp_s=(0.2, 1.5), open_mcp=JOINT_LIMITS["FFJ2"],
              open_pip=JOINT_LIMITS["FFJ1"], thumb2_opp=JOINT_LIMITS["THJ4"], thumb2_flex=JOINT_LIMITS["THJ3"],
              close_start_s=(1.2, DEMO_DURATION_S), close_s=(0.2, 1.5), close_mcp=JOINT_LIMITS["FFJ2"],
              close_pip=JOINT_LIMITS["FFJ1"], turn2=(-0.7, 0.7), turn2_start_s=(2.0, 5.0), turn2_s=(0.2, 1.5),
              gait_tilt=(-0.6, 0.6), gait_stagger_s=(-1.0, 1.0), roll=(-0.8, 0.8), roll_start_s=(3.0, 5.5),
              roll_s=(0.2, 1.0))
"""Range of each parameter: joint limits for angles; the lift and the turn end by 5 s (the demo
lasts 6 s), and the wrist's target after the turn stays within WRJ1's limits; the second closing
starts once the fingers have reopened, and a regrasp or closing starting at the demo's end is none;
the roll ends by `ROLL_END_S`."""
ROLL_END_S = 5.75
"""Latest end of the roll, s: the success rule wants the tube still over the last 0.25 s."""
RESTING_HEIGHT_M = 0.025
"""Height of the tube's centre lying on the table (its radius)."""


class Rehearsal:
    """Plays strategies at headings on one in-process driver and scores them.

    The driver and its resets are an `InProcessSampleSource`'s; a strategy is played by
    `operator.play_demonstration` (as `demonstrate` plays it) and its demonstration is
    replayed open-loop by the source itself (as the generalisation study evaluates it).
    """

    def __init__(self, held: bool = False):
        from adroit_learner_node.inprocess import InProcessSampleSource
        from adroit_policy_node.teleop import TeleopMapping
        from adroit_sim_node.model import tendon_jacobian

        self.source = InProcessSampleSource(pickup_sim_params(0.0), HAND_OBJECT)
        self.mapping = TeleopMapping(tendon_jacobian())
        self.held = held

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
            return float(np.mean([rollout_score(self.play(strategy, heading_deg + o, seed, noise), self.held)
                                  for o in offsets for seed in seeds]))
        demo = self.demonstration(strategy, heading_deg)
        if demo is None:
            return rollout_score(None)
        return float(np.mean([rollout_score(outcome_of(demo.x), self.held)] + [
            rollout_score(self.replay(demo, heading_deg + o, seed, noise), self.held)
            for o in offsets for seed in seeds]))


def outcome_of(states: np.ndarray) -> tuple[pickup.PickupOutcome, float]:
    """The success rule's outcome of (T+1, 100) states, and the tube centre's highest height, m."""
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


def repaired(values: dict[str, float]) -> Strategy:
    """The strategy of `values`, clipped into `BOUNDS`: the lift and the turn end by 5 s, the roll
    by `ROLL_END_S`, and the wrist's target after the turn stays within WRJ1's limits."""
    values = {name: float(np.clip(value, *BOUNDS[name])) for name, value in values.items()}
    values["lift_s"] = min(values["lift_s"], 5.0 - values["lift_start_s"])
    values["turn_s"] = max(BOUNDS["turn_s"][0], min(values["turn_s"], 5.0 - values["turn_start_s"]))
    values["turn_start_s"] = min(values["turn_start_s"], 5.0 - values["turn_s"])
    values["roll_s"] = max(BOUNDS["roll_s"][0], min(values["roll_s"], ROLL_END_S - values["roll_start_s"]))
    lo, hi = JOINT_LIMITS["WRJ1"]
    values["turn"] = float(np.clip(values["turn"], lo - values["wrist_dev"], hi - values["wrist_dev"]))
    values["close_start_s"] = min(max(values["close_start_s"], values["regrasp_start_s"] + values["regrasp_s"]),
                                  DEMO_DURATION_S)
    return Strategy(**values)


def mutate(strategy: Strategy, rng: np.random.Generator, scale: float) -> Strategy:
    values = {}
    for name, value in dataclasses.asdict(strategy).items():
        if rng.random() < 0.4:
            value += scale * STEP[name] * rng.normal()
        values[name] = value
    return repaired(values)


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
             turn: float | None = None, start: Strategy | None = None, method: str = "es",
             popsize: int = 16, sigma: float = 1.0, held: bool = False,
             keep=None) -> tuple[Strategy, float]:
    """The best strategy found for `heading_deg` and its score (> 5: it succeeds in every rollout).

    From `start` if given, else from the best known strategy; with `turn` (rad), the starts
    also include every known strategy turned by it (`turned_starts`). `method` "es" is the
    (1+1) search of the module docstring (`budget` candidates); "cma" is `cma_search` for
    `budget` generations of `popsize` candidates from step `sigma`. `held`: `rollout_score`'s.
    `keep(strategy, score)`, if given, is called with each new best, so a search that is
    stopped keeps what it found.
    """
    if method not in ("es", "cma"):
        raise ValueError(f"method: expected 'es' or 'cma', got {method!r}")
    seed = int(abs(heading_deg) * 10) + 1 if seed is None else seed
    rng = np.random.default_rng(seed)
    rehearsal = Rehearsal(held)
    starts = [FRONT, TURNED] + [s for _, s in STRATEGIES if s not in (FRONT, TURNED)]
    if turn is not None:
        starts += turned_starts(starts, turn)
    if start is not None:
        starts = [start]
    def score(strategy: Strategy) -> float:
        return rehearsal.score(strategy, heading_deg, offsets, noise, seeds, replay)

    best, best_score = max(((s, score(s)) for s in starts), key=lambda p: p[1])
    if method == "cma":
        return cma_search(score, best, budget, popsize, sigma, seed, report, start_score=best_score, keep=keep)
    report(f"start: score {best_score:.2f}")
    for n in range(1, budget + 1):
        scale = (0.5 if best_score > 5.0 else 1.0) * (2.0 if rng.random() < 0.15 else 1.0)
        candidate = mutate(best, rng, scale)
        value = score(candidate)
        if value > best_score:
            best, best_score = candidate, value
            report(f"candidate {n}: score {value:.2f}")
            if keep is not None:
                keep(best, best_score)
        if best_score > 5.5 and n > budget // 2:
            break
    return best, best_score


def to_vector(strategy: Strategy) -> np.ndarray:
    """The strategy's parameters in units of their `STEP` (the search's coordinates)."""
    return np.array([getattr(strategy, k) / STEP[k] for k in STEP])


def from_vector(z: np.ndarray) -> Strategy:
    """The strategy at search coordinates `z`, `repaired` as `mutate` repairs a candidate."""
    return repaired({k: float(v * STEP[k]) for k, v in zip(STEP, z)})


def cma_search(score, start: Strategy, generations: int, popsize: int = 16, sigma: float = 1.0,
               seed: int = 0, report=print, start_score: float | None = None,
               keep=None) -> tuple[Strategy, float]:
    """Maximise `score(strategy)` by CMA-ES (Hansen's (mu/mu_w, lambda) form with rank-one and
    rank-mu updates and step-size control) from `start`, in `STEP` units with initial step
    `sigma`; candidates are repaired into `BOUNDS` (`from_vector`) and the repaired point is
    what the update sees. Where no candidate lifts the tube the (1+1) search's small steps
    rarely leave the plateau; a population ranks the small differences in lift and alignment
    and adapts its spread. `start_score`: the start's score if already known (else it is scored).
    `keep(strategy, score)`, if given, is called with each new best. Returns the best strategy
    evaluated and its score."""
    rng = np.random.default_rng(seed)
    n = len(STEP)
    mu = popsize // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mueff = 1.0 / np.sum(w ** 2)
    cc, cs = (4 + mueff / n) / (n + 4 + 2 * mueff / n), (mueff + 2) / (n + mueff + 5)
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    damps = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs
    chi_n = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
    mean, C = to_vector(start), np.eye(n)
    pc, ps = np.zeros(n), np.zeros(n)
    best, best_score = start, score(start) if start_score is None else start_score
    report(f"start: score {best_score:.2f}")
    for g in range(1, generations + 1):
        vals, vecs = np.linalg.eigh(C)
        B, D = vecs, np.sqrt(np.maximum(vals, 1e-20))
        ys = (rng.standard_normal((popsize, n)) * D) @ B.T
        points = [to_vector(from_vector(mean + sigma * y)) for y in ys]
        candidates = [from_vector(z) for z in points]
        scores = np.array([score(c) for c in candidates])
        order = np.argsort(-scores)
        if scores[order[0]] > best_score:
            best, best_score = candidates[order[0]], float(scores[order[0]])
            if keep is not None:
                keep(best, best_score)
        y = (np.array(points)[order[:mu]] - mean) / sigma
        step = w @ y
        mean = mean + sigma * step
        inv_sqrt = B @ np.diag(1 / D) @ B.T
        ps = (1 - cs) * ps + math.sqrt(cs * (2 - cs) * mueff) * inv_sqrt @ step
        hsig = np.linalg.norm(ps) / math.sqrt(1 - (1 - cs) ** (2 * g)) / chi_n < 1.4 + 2 / (n + 1)
        pc = (1 - cc) * pc + hsig * math.sqrt(cc * (2 - cc) * mueff) * step
        C = ((1 - c1 - cmu) * C + c1 * (np.outer(pc, pc) + (not hsig) * cc * (2 - cc) * C)
             + cmu * (y.T * w) @ y)
        sigma *= math.exp((cs / damps) * (np.linalg.norm(ps) / chi_n - 1))
        report(f"generation {g}: best {scores[order[0]]:.2f}, mean {scores.mean():.2f}, "
               f"sigma {sigma:.2f}, best so far {best_score:.2f}")
    return best, best_score


def plays_alike(a: Strategy, b: Strategy) -> bool:
    """True if the two strategies give the operator the same glove angles at every frame of the
    demonstration (`ScriptedOperator.glove_at_step`), so that everything played from them is the
    same: a phase's timing while its amount is 0 (`roll_start_s` with no `roll`, the turn's with
    no `turn`), or the regrasp's targets while it starts at the demo's end."""
    one, other = ScriptedOperator(0.0, strategy=a), ScriptedOperator(0.0, strategy=b)
    return all(np.array_equal(one.glove_at_step(k), other.glove_at_step(k)) for k in range(one.steps + 1))


def coordinate_search(score, start: Strategy, params=tuple(STEP), steps=(-1.0, -0.5, 0.5, 1.0), passes: int = 1,
                      report=print, keep=None, start_score: float | None = None,
                      confirm=None, alike=plays_alike) -> tuple[Strategy, float]:
    """Maximise `score(strategy)` one parameter at a time: for each of `params` in turn, the
    candidates move it by each of `steps` times its `STEP` (`repaired` into `BOUNDS`; a move the
    repair undoes is not tried, nor one that `alike(candidate, current)` says plays the same, by
    default `plays_alike`: its score could only be the current one's), and the best candidate
    replaces the current strategy if it scores strictly higher (ties keep the current one).
    `passes` rounds over `params`. `keep(strategy, score)`, if given, is called with each new
    best. Returns the best strategy and its score.

    `confirm`, if given, is a second score on other data (`cell_scorer` on another study seed's
    trials): the best of many candidates on one set of trials is partly the luckiest on those
    trials, so a candidate that beats the current strategy replaces it only if it also scores
    strictly higher by `confirm`."""
    check_params(params)
    best = start
    best_score = score(start) if start_score is None else start_score
    report(f"start: score {best_score:.3f}")
    if confirm is not None:
        best_confirmed = confirm(start)
        report(f"start: confirming score {best_confirmed:.3f}")
    for n in range(1, passes + 1):
        for name in params:
            here = getattr(best, name)
            candidates = {}
            for m in steps:
                c = repaired({**dataclasses.asdict(best), name: here + m * STEP[name]})
                if c != best:
                    candidates.setdefault(getattr(c, name), c)
            live = {v: c for v, c in candidates.items() if alike is None or not alike(c, best)}
            scored = [(value, c, score(c)) for value, c in sorted(live.items())]
            unplayed = len(candidates) - len(live)
            report(f"pass {n}, {name} from {here:.4f}: " + ", ".join(f"{v:.4f} {sc:.3f}" for v, _, sc in scored)
                   + (f" ({unplayed} playing as the current strategy, not scored)" if unplayed else ""))
            if scored:
                value, c, sc = max(scored, key=lambda t: t[2])
                if sc > best_score:
                    if confirm is not None:
                        confirmed = confirm(c)
                        report(f"pass {n}: {name} = {value:.4f} confirming score {confirmed:.3f} against "
                               f"{best_confirmed:.3f}: " + ("kept" if confirmed > best_confirmed else "refused"))
                        if confirmed <= best_confirmed:
                            continue
                        best_confirmed = confirmed
                    best, best_score = c, sc
                    report(f"pass {n}: {name} = {value:.4f}, score {sc:.3f}")
                    if keep is not None:
                        keep(best, best_score)
    return best, best_score


def check_params(params) -> None:
    """ValueError naming the unknown names unless `params` are some of the `Strategy` parameters."""
    unknown = sorted(set(params) - set(STEP))
    if unknown or not params:
        raise ValueError(f"--params: unknown {unknown}; the parameters are {sorted(STEP)}, got {list(params)}")


def cell_scorer(heading_deg: float, study_seed: int = 3, trials: int = 100, pool=None):
    """`score(strategy)`: the success of its teleop law over the default study's cell of `heading_deg`
    on study seed `study_seed`'s cell trials (`generalize.study.measure_cell`, in a scratch
    directory), on the trial pool `pool` (None: in process)."""
    import tempfile

    from adroit_learner_node.generalize import study as st

    settings = st.StudySettings(out=Path("."), seed=study_seed, trials=trials)
    i = condition_of(heading_deg, st.Study(settings).angles)

    def score(strategy: Strategy) -> float:
        with tempfile.TemporaryDirectory() as d:
            cell = st.measure_cell(dataclasses.replace(settings, out=Path(d)), i, strategy, pool)
        return cell.success("fig12c_start")

    return score


def condition_of(heading_deg: float, angles) -> int:
    """Index of the study condition at `heading_deg`; a clear error naming the conditions otherwise."""
    found = [i for i, a in enumerate(angles) if math.isclose(a, heading_deg, abs_tol=1e-6)]
    if not found:
        raise SystemExit(f"--heading {heading_deg:g}: --cell and --method cell work at a condition of the study, "
                         "whose headings are " + ", ".join(f"{a:g}" for a in angles) + " deg")
    return found[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--heading", type=float, required=True, help="tube heading, deg")
    parser.add_argument("--budget", type=int, default=None,
                        help="es: candidates to try (default 600); cma: generations (600); cell: passes (1)")
    parser.add_argument("--offsets", type=float, nargs="+", default=[0.0], help="deg around the heading to score")
    parser.add_argument("--noise", type=float, default=0.0, help="initial-state noise fraction of the rollouts")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="initial-state seeds of the rollouts")
    parser.add_argument("--turn", type=float, default=None,
                        help="also start from every known strategy turning the wrist by this much (rad) "
                             "while lifting, from the WRJ1 limit opposite the turn")
    parser.add_argument("--seed", type=int, default=None, help="seed of the search (default: from the heading)")
    parser.add_argument("--replay", action="store_true",
                        help="score the open-loop replay of the demonstration at the offsets and seeds")
    parser.add_argument("--method", choices=("es", "cma", "cell"), default="es",
                        help="es: (1+1) search, --budget candidates; cma: CMA-ES, --budget generations; "
                             "cell: coordinate search scored over the study cell, --budget passes")
    parser.add_argument("--params", nargs="+", default=None, metavar="NAME",
                        help="cell: the parameters searched, in this order (default: all)")
    parser.add_argument("--steps", type=float, nargs="+", default=[-1.0, -0.5, 0.5, 1.0],
                        help="cell: each candidate's move, in units of the parameter's STEP (default %(default)s)")
    parser.add_argument("--popsize", type=int, default=16, help="cma: candidates per generation")
    parser.add_argument("--sigma", type=float, default=1.0, help="cma: initial step, in units of each STEP")
    parser.add_argument("--start", type=Path, default=None,
                        help="start from the strategy in this JSON file (as --out writes it)")
    parser.add_argument("--held", action="store_true",
                        help="count the alignment only as far as the tube is held up (rollout_score)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write the best strategy and its score as JSON, at each new best")
    parser.add_argument("--cell", type=Path, default=None, metavar="DIR",
                        help="search nothing: measure the strategy in the study's cell of --heading, in DIR")
    parser.add_argument("--learn", action="store_true", help="--cell: also learn and measure the local policy")
    parser.add_argument("--study-seed", type=int, default=None,
                        help="--cell: the study's seed (default 0); --method cell: the seed of the cell trials "
                             "it scores on (default 3, which no reported study uses)")
    parser.add_argument("--confirm-seed", type=int, default=None,
                        help="--method cell: a candidate that beats the current strategy is kept only if it "
                             "also succeeds more often on this study seed's cell trials (default 4)")
    parser.add_argument("--no-confirm", action="store_true",
                        help="--method cell: keep the best candidate on the search's trials alone")
    parser.add_argument("--trials", type=int, default=100,
                        help="--cell, --method cell: trials in the cell, as the study's --trials (default %(default)s)")
    parser.add_argument("--workers", type=int, default=1,
                        help="--cell, --method cell: trial processes (default %(default)s)")
    args = parser.parse_args(argv)
    start = None
    if args.start is not None:
        start = load_strategy(args.start)
    if args.cell is not None:
        return measure(args.heading, start, args.cell, 0 if args.study_seed is None else args.study_seed,
                       args.learn, args.trials, args.workers)

    def write(strategy: Strategy, score: float) -> None:
        """The best so far to ``--out`` (atomically: a stopped search leaves a whole file)."""
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(json.dumps({"heading_deg": args.heading, "score": score,
                                   "strategy": dataclasses.asdict(strategy)}, indent=1) + "\n")
        tmp.replace(args.out)

    keep = write if args.out is not None else None
    if args.method == "cell":
        return search_cell(args, start, keep)
    args.budget = 600 if args.budget is None else args.budget
    strategy, score = practise(args.heading, args.budget, tuple(args.offsets), args.noise, tuple(args.seeds),
                               args.replay, args.seed, turn=args.turn, start=start, method=args.method,
                               popsize=args.popsize, sigma=args.sigma, held=args.held, keep=keep)
    print(f"heading {args.heading:g} deg: score {score:.2f} ({'succeeds' if score > 5 else 'fails'})")
    print(repr(strategy))
    if keep is not None:
        keep(strategy, score)
    return 0


def measure(heading_deg: float, strategy: Strategy | None, out: Path, study_seed: int = 0, learn: bool = False,
            trials: int = 100, workers: int = 1) -> int:
    """``--cell``: `measure_cell` at the default study's condition of `heading_deg`; prints and writes cell.json."""
    from adroit_learner_node.generalize import study as st
    from adroit_learner_node.generalize import trials as tr

    try:
        settings = st.StudySettings(out=out, seed=study_seed, trials=trials, workers=workers)
    except ValueError as exc:
        raise SystemExit(f"--cell: {exc}") from exc
    i = condition_of(heading_deg, st.Study(settings).angles)
    try:
        with tr.TrialPool(workers) as pool:
            cell = st.measure_cell(settings, i, strategy, pool, learn)
    except FileExistsError as exc:
        raise SystemExit(f"--cell: {exc}") from exc
    lo = cell.heading_deg - cell.half_cell_deg
    print(f"condition c{i:02d} at {cell.heading_deg:g} deg (cell {lo:g} to {cell.heading_deg + cell.half_cell_deg:g} "
          f"deg, study seed {study_seed}): its demonstration {'succeeds' if cell.demo_success else 'fails'}")
    record = {"heading_deg": cell.heading_deg, "condition": i, "study_seed": study_seed,
              "strategy": None if strategy is None else dataclasses.asdict(strategy),
              "demo_success": cell.demo_success, "groups": {}}
    for group, label in (("fig12c_start", "teleop law (figure 12c)"), ("fig12b_local", "local policy (figure 12b)")):
        if group in cell.rows:
            parts = cell.by_part(group)
            record["groups"][group] = {"success": cell.success(group), "trials": len(cell.rows[group]),
                                       "by_part": parts}
            print(f"{label}: {100 * cell.success(group):.0f} % of {len(cell.rows[group])} trials; by sixth of "
                  f"the cell from {lo:g} deg: " + " ".join(f"{a}/{b}" for a, b in parts))
    (Path(out) / "cell.json").write_text(json.dumps(record, indent=1) + "\n")
    return 0


def search_cell(args, start: Strategy | None, keep) -> int:
    """``--method cell``: `coordinate_search` scored by `cell_scorer`; prints each pass's candidates."""
    from adroit_learner_node.generalize import trials as tr

    seed = 3 if args.study_seed is None else args.study_seed
    confirm_seed = None if args.no_confirm else (4 if args.confirm_seed is None else args.confirm_seed)
    if confirm_seed == seed:
        raise SystemExit(f"--confirm-seed {confirm_seed}: must differ from the search's study seed {seed}")
    params = tuple(args.params) if args.params else tuple(STEP)
    with tr.TrialPool(args.workers) as pool:
        try:  # refuses a heading off the study's conditions, then bad study settings
            score = cell_scorer(args.heading, seed, args.trials, pool)
            confirm = None if confirm_seed is None else cell_scorer(args.heading, confirm_seed, args.trials, pool)
        except ValueError as exc:
            raise SystemExit(f"--method cell: {exc}") from exc
        start = dict(STRATEGIES).get(args.heading) if start is None else start
        if start is None:
            raise SystemExit(f"--method cell: no strategy was practised at {args.heading:g} deg; give --start")
        try:
            check_params(params)
        except ValueError as exc:
            raise SystemExit(str(exc)) from exc
        strategy, value = coordinate_search(score, start, params, tuple(args.steps),
                                            1 if args.budget is None else args.budget,
                                            report=lambda line: print(line, flush=True), keep=keep,
                                            confirm=confirm)
    print(f"heading {args.heading:g} deg: {100 * value:.0f} % of the cell's {args.trials} trials (study seed {seed})")
    print(repr(strategy))
    return 0


REQUIRED_FIELDS = frozenset(f.name for f in dataclasses.fields(Strategy)) - set(REGRASP_FIELDS)
"""The fields a strategy file must have; those of the regrasp (`operator.REGRASP_FIELDS`) may be
missing, as in files written before it: then the strategy has none."""


def load_strategy(path: Path) -> Strategy:
    """The strategy in a JSON file written by ``--out``; a clear error for anything else."""
    try:
        values = json.loads(Path(path).read_text())["strategy"]
        fields = {f.name for f in dataclasses.fields(Strategy)}
        if not isinstance(values, dict) or not REQUIRED_FIELDS <= set(values) <= fields:
            raise ValueError(f"expected the fields {sorted(REQUIRED_FIELDS)}, and optionally "
                             f"{sorted(fields - REQUIRED_FIELDS)}")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values.values()):
            raise ValueError("every value must be a finite number")
        return Strategy(**{k: float(v) for k, v in values.items()})
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise SystemExit(f"--start {path}: not a strategy file ({exc})") from exc


if __name__ == "__main__":
    raise SystemExit(main())
