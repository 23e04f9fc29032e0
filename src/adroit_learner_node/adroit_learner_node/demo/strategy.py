"""A scripted-operator strategy: how to pick the tube up, as parameters of the glove's script.

`Strategy` holds the targets and timings that `operator.ScriptedOperator` plays as glove
angles over time; the strategy library (`demo/data/strategies.yaml`, `demo.library`) holds
the tuned ones, one per practiced heading.
"""

from __future__ import annotations

from dataclasses import dataclass

DEMO_DURATION_S = 6.0
"""Length of the scripted demonstration: the lift ends at 5 s, then 1 s of holding."""


@dataclass(frozen=True)
class Strategy:
    """One way of picking the tube up; angles in rad, times in s from the start.

    Attributes:
        wrist_dev: WRJ1 target (turns the hand toward the tube), reached at 1 s.
        thumb_opp, thumb_flex: THJ4 (under the palm) and THJ3 (down to the table) targets.
        thumb_j1, thumb_j0: THJ1 and THJ0 targets (thumb tip posture).
        thumb_s: time the thumb reaches its targets (moving linearly from 0).
        curl_mcp, curl_pip: final J2 and J1 of the four fingers.
        curl_start_s, curl_s: when the fingers start curling and how long it takes.
        wrist_flex: WRJ0 while curling (keeps the palm over the tube).
        spread: finger abduction (J3 magnitude, see `operator.SPREAD_SIGN`), reached at 1 s.
        lift: WRJ0 at the end of the lift (negative = extension, lifts the hand).
        lift_start_s, lift_s: when the lift starts and how long it takes.
        turn: change of WRJ1 after the grasp (the reorientation of the paper's figure 10:
            the hand turns the tube it holds about the palm normal, toward x), rad;
            0 = none (the strategies found before it had none).
        turn_start_s, turn_s: when the turn starts and how long it takes.
        lf_cup: LFJ4 target (the little finger's metacarpal cups the palm's ulnar side),
            reached with the thumb's targets; 0 = flat, as the strategies before it.
        regrasp_start_s, regrasp_s: the regrasp (some strategies): from `regrasp_start_s`, over
            `regrasp_s`, the fingers reopen to J2 `open_mcp`, J1 `open_pip` and the thumb moves
            to THJ4 `thumb2_opp`, THJ3 `thumb2_flex`; `DEMO_DURATION_S` (the default) = none,
            as the strategies before it.
        close_start_s, close_s, close_mcp, close_pip: then the fingers close again to J2
            `close_mcp`, J1 `close_pip`: a first curl that sweeps the tube into place and a
            second that grasps it (the paper's "auxiliary finger motions to reposition the
            rod"); `DEMO_DURATION_S` = none.
        turn2, turn2_start_s, turn2_s: a second change of WRJ1, rad, as `turn`; 0 = none.
        gait_tilt, gait_stagger_s: a finger gait (some strategies): each finger's curl and
            closing targets (J2 and J1) change by `gait_tilt` times its `operator.GAIT_RANK` (-1 index
            ... +1 little finger) and their starts by `gait_stagger_s` times it, so the fingers
            close one after another, or some further than others, and roll a tube lying across
            them about the palm normal; 0 = all four together, as the strategies before it.
        roll, roll_start_s, roll_s: a roll after the grasp (some strategies): from `roll_start_s`,
            over `roll_s`, each finger's J2 and J1 targets change by `roll` times its `GAIT_RANK`,
            so the fingers holding the tube against the palm turn it in the hand about the palm
            normal, further than the wrist, at its limit, can; 0 = none, as the strategies before it.
    """

    wrist_dev: float = 0.0
    thumb_opp: float = 1.0
    thumb_flex: float = 1.2
    thumb_j1: float = 0.0
    thumb_j0: float = 0.0
    thumb_s: float = 1.0
    curl_mcp: float = 1.2
    curl_pip: float = 1.2
    curl_start_s: float = 1.0
    curl_s: float = 1.5
    wrist_flex: float = 0.2
    spread: float = 0.0
    lift: float = -0.6
    lift_start_s: float = 3.5
    lift_s: float = 1.5
    turn: float = 0.0
    turn_start_s: float = 3.5
    turn_s: float = 1.0
    lf_cup: float = 0.0
    regrasp_start_s: float = DEMO_DURATION_S
    regrasp_s: float = 0.5
    open_mcp: float = 0.3
    open_pip: float = 0.3
    thumb2_opp: float = 0.9
    thumb2_flex: float = 1.2
    close_start_s: float = DEMO_DURATION_S
    close_s: float = 0.6
    close_mcp: float = 1.4
    close_pip: float = 1.4
    turn2: float = 0.0
    turn2_start_s: float = 4.5
    turn2_s: float = 0.5
    gait_tilt: float = 0.0
    gait_stagger_s: float = 0.0
    roll: float = 0.0
    roll_start_s: float = 5.0
    roll_s: float = 0.5
