"""The strategy searches: a (1+1) evolution strategy, CMA-ES and a coordinate search.

Every `Strategy` parameter is searched in units of its own scale (`STEP`) and repaired into
its range (`BOUNDS`, `repaired`), the regrasp's too (`Strategy.regrasp_start_s` and after
it): from a strategy without one (its start at the demo's end), a step that moves the start
earlier adds one.

* `practice_heading`: the (1+1) search (or CMA-ES) of a strategy at one heading. From the
  best of the starting strategies (`FRONT`, `TURNED` and the library's; with `turn`, also
  each of them grasping with the wrist at a limit and turning by that much while lifting),
  each candidate changes every parameter with probability 0.4 by a Gaussian step of its own
  scale, doubled in 15 % of the candidates and halved once a success is found, and is kept
  when it scores higher (`Rehearsal.score`). It stops after `budget` candidates, or after
  half of them once the score exceeds 5.5.
* `cma_search`: CMA-ES, generations of a population drawn around a mean with an adapted
  covariance. Where no candidate lifts the tube the scores differ only a little (how far the
  tube was raised or turned), and the (1+1) search's steps seldom leave that plateau; the
  population ranks those small differences.
* `coordinate_search`: one parameter at a time, each moved by a few multiples of its `STEP`,
  the best candidate kept if it scores strictly higher (and, with `confirm`, also by a second
  score on other trials); a candidate that plays exactly as the current strategy
  (`plays_alike`) is not scored.

Contact makes the outcome sensitive to the last digits of the parameters, so a re-run
finds a strategy of the same kind, not the same numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from adroit_msgs_py.layout import JOINT_LIMITS
from adroit_learner_node.demo.operator import FRONT, STRATEGIES, TURNED, ScriptedOperator
from adroit_learner_node.demo.practice.rehearse import Rehearsal
from adroit_learner_node.demo.strategy import DEMO_DURATION_S, Strategy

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


def default_seed(heading_deg: float) -> int:
    """The search's seed when none is given: from the heading, 10 |heading| + 1."""
    return int(abs(heading_deg) * 10) + 1


METHODS = ("one-plus-one", "cma")
"""The searches of `practice_heading`: the (1+1) evolution strategy and CMA-ES."""


def practice_heading(heading_deg: float, budget: int = 600, offsets=(0.0,), noise: float = 0.0, seeds=(0,),
                     replay: bool = False, seed: int | None = None, report=print,
                     turn: float | None = None, start: Strategy | None = None, method: str = "one-plus-one",
                     popsize: int = 16, sigma: float = 1.0, held: bool = False,
                     keep=None, rehearsal: Rehearsal | None = None) -> tuple[Strategy, float]:
    """The best strategy found for `heading_deg` and its score (> 5: it succeeds in every rollout).

    From `start` if given, else from the best known strategy; with `turn` (rad), the starts
    also include every known strategy turned by it (`turned_starts`). `method` "one-plus-one" is
    the (1+1) search of the module docstring (`budget` candidates); "cma" is `cma_search` for
    `budget` generations of `popsize` candidates from step `sigma`. The rollouts are
    `Rehearsal.score`'s (`offsets`, `noise`, `seeds`, `replay`) on `rehearsal` (default: a new
    one; `held`: `rollout_score`'s). `keep(strategy, score)`, if given, is called with each new
    best, so a search that is stopped keeps what it found. The search's seed is `seed`, by
    default derived from the heading.
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if rehearsal is None:
        rehearsal = Rehearsal(held)
    seed = default_seed(heading_deg) if seed is None else seed
    rng = np.random.default_rng(seed)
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
    """Maximize `score(strategy)` by CMA-ES (Hansen's (mu/mu_w, lambda) form with rank-one and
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
    """Maximize `score(strategy)` one parameter at a time: for each of `params` in turn, the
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


