"""The scripted operator: a stand-in for a person wearing a data glove, for the tube pickup.

A person sees the tube lying on the table and moves their hand; the glove
reports their joint angles q^c(t), and the teleop mapping (paper eq. 2,
`adroit_policy_node.teleop.TeleopMapping`) turns them into valve commands. This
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

Tuned by experiment against the MuJoCo driver (see docs/pickup.md): `FRONT`
(found at 0 deg), `TURNED` (later curling, the wrist turned to its limit; found
at 15 deg) and the strategies of `PRACTISED`, found by search at -81, -63, -45,
-27, -9, 9, 27, 45, 63 and 81 deg (those at -81, -63 and -45 grasp with the wrist turned clockwise
and turn the tube back while lifting; the one at 45 also cups the little finger's
metacarpal; those at 63 and 81 regrasp, phase 6, those at 45 and 81 curl their fingers in
a gait, `Strategy.gait_stagger_s`, and the one at 63 rolls the tube in the hand, phase 7); a
heading gets the strategy practised nearest to it, a tube having no front (89 deg is 8 deg
from 81 and 10 from -81). All but those at -9 and 9 were
last searched for robustness over their whole +-9 deg cell (docs/pickup.md, fifth, seventh,
eighth, ninth and twelfth rounds; the one at 63 refined in the fourteenth by the cell measure
itself, ``practice --method cell``, and given its roll in the sixteenth).
Between and beyond them the tube is often lifted but not square to x, or
knocked away: measured, not hidden.

`demonstrate()` runs the operator through the teleop mapping on an in-process
driver, exactly as the lockstep graph does, and returns a `DemoTrajectory`
on the 20 Hz grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from itertools import dropwhile

import numpy as np

from adroit_msgs_py import names
from adroit_msgs_py.layout import HAND_OBJECT, StateLayout
from adroit_learner_node.tasks import hand_pose

CONTROL_PERIOD_S = 0.05
"""The 20 Hz grid of the controller (and of the lockstep sim's frames)."""
DEMO_DURATION_S = 6.0
"""Length of the scripted demonstration: the lift ends at 5 s, then 1 s of holding."""
FINGERS = ("FF", "MF", "RF", "LF")
SPREAD_SIGN = {"FF": -1.0, "MF": -0.3, "RF": 0.3, "LF": 1.0}
"""Abduction (J3) per finger for a positive `Strategy.spread`: fingers fan out."""
GAIT_RANK = {"FF": -1.0, "MF": -1.0 / 3.0, "RF": 1.0 / 3.0, "LF": 1.0}
"""Each finger's place across the palm, index to little finger, for `Strategy.gait_tilt` and
`Strategy.gait_stagger_s`."""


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
        spread: finger abduction (J3 magnitude, see `SPREAD_SIGN`), reached at 1 s.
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
            closing targets (J2 and J1) change by `gait_tilt` times its `GAIT_RANK` (-1 index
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


REGRASP_FIELDS: tuple[str, ...] = tuple(dropwhile(lambda name: name != "regrasp_start_s",
                                                  (f.name for f in fields(Strategy))))
"""The `Strategy` fields of the regrasp, the second turn and the finger gait, declared last: their
defaults mean none, so a strategy written before them is the same strategy without them."""

FRONT = Strategy()
"""Tube roughly square to the knuckles: thumb first, then a full curl (found at 0 deg)."""
TURNED = Strategy(wrist_dev=0.14, thumb_opp=0.79, thumb_flex=0.86, thumb_j1=0.18, thumb_j0=-0.29,
                  thumb_s=2.03, curl_mcp=0.93, curl_pip=0.99, curl_start_s=2.0, curl_s=0.84,
                  wrist_flex=-0.02, spread=0.08)
"""Tube turned counter-clockwise: wrist turned toward it, thumb and curl later (found at 15 deg)."""
PRACTISED: tuple[tuple[float, Strategy], ...] = (
    (-81.0, Strategy(
        wrist_dev=-0.524, thumb_opp=0.5260552941200606, thumb_flex=1.0354981196940731,
        thumb_j1=-0.06172017974303069, thumb_j0=-0.6687851509995437, thumb_s=2.60598700203749,
        curl_mcp=0.7262265645832134, curl_pip=1.571, curl_start_s=0.13338346842476326,
        curl_s=0.7871663343535182, wrist_flex=0.1775666236099782, spread=0.10738089969615336, lift=-0.785,
        lift_start_s=2.930301266670205, lift_s=1.7382709587764982, turn=0.6990000000000001,
        turn_start_s=3.665283447831371, turn_s=0.7967534103723208, lf_cup=0.013631034600718045)),
    (-63.0, Strategy(
        wrist_dev=-0.27262631470515447, thumb_opp=0.8004725949943708, thumb_flex=1.2926046438917176,
        thumb_j1=0.47790225679290704, thumb_j0=-0.22696868698930947, thumb_s=0.6111296565944474,
        curl_mcp=0.6218117921591928, curl_pip=1.2598813559926179, curl_start_s=2.996049320479184,
        curl_s=2.301038550789399, wrist_flex=0.4735565017184614, spread=0.1471819977164863, lift=-0.785,
        lift_start_s=3.8150202103668316, lift_s=0.6862773418885176, turn=0.4434503154488498,
        turn_start_s=3.568929593592709, turn_s=1.431070406407291, lf_cup=0.05261205793736634,
        turn2=0.17423840447147815, turn2_start_s=4.860488557973909, gait_tilt=0.22061073261365466,
        roll=0.44378432684900215, roll_s=0.5226061925947397)),
    (-45.0, Strategy(
        wrist_dev=-0.4232201492127391, thumb_opp=1.047, thumb_flex=1.242135416483149,
        thumb_j1=0.2272017497347831, thumb_j0=-0.1453145139317704, thumb_s=1.2801365831089433,
        curl_mcp=1.4467875264226027, curl_pip=0.8353628831385803, curl_start_s=2.744733420293688,
        curl_s=1.1326180628765765, wrist_flex=0.23667056516061563, spread=0.05501173765113489, lift=-0.785,
        lift_start_s=3.14083390371437, lift_s=0.5, turn=0.598220149212739, turn_start_s=3.832983585601317,
        turn_s=1.075384846125575, lf_cup=0.08555585000764637)),
    (-27.0, Strategy(
        wrist_dev=0.175, thumb_opp=0.9133613954691542, thumb_flex=1.309, thumb_j1=0.5159886463220318,
        thumb_j0=-0.24336756451387023, thumb_s=1.2774223313197184, curl_mcp=0.7394350739164723,
        curl_pip=1.0671938204728157, curl_start_s=2.4781791051424933, curl_s=1.140697626281827,
        wrist_flex=-0.03621098889896328, spread=0.219250483897656, lift=-0.7657150351945832,
        lift_start_s=3.752210727435721, lift_s=0.8057877305405104, turn=0.0,
        turn_start_s=3.8662178283331388, turn_s=1.0243597324361593, lf_cup=0.0)),
    (-9.0, Strategy(
        wrist_dev=-0.015902473162373275, thumb_opp=0.8701733860970612, thumb_flex=1.309,
        thumb_j1=0.11620239246906933, thumb_j0=-0.10242801713862601, thumb_s=1.196611942551431,
        curl_mcp=0.9822882281628212, curl_pip=1.571, curl_start_s=1.6054117882947034,
        curl_s=0.9764673509839435, wrist_flex=0.5220631140169315, spread=0.1383461632153279,
        lift=-0.7845813820302274, lift_start_s=3.518703167300933, lift_s=0.8996230723544281)),
    (9.0, Strategy(
        wrist_dev=0.175, thumb_opp=0.9039159684535161, thumb_flex=1.309, thumb_j1=0.524,
        thumb_j0=-0.2942047724739979, thumb_s=1.7241438592888456, curl_mcp=0.7394350739164723,
        curl_pip=1.031862644010067, curl_start_s=2.500654717786331, curl_s=1.191618347176256,
        wrist_flex=0.057285397787934095, spread=0.2470346460342097, lift=-0.785,
        lift_start_s=3.752210727435721, lift_s=0.8597228070688183)),
    (27.0, Strategy(
        wrist_dev=0.175, thumb_opp=0.2328480536373842, thumb_flex=1.309, thumb_j1=0.43204775498200443,
        thumb_j0=-0.21971571315857905, thumb_s=1.3644241427723254, curl_mcp=0.6783494206748737,
        curl_pip=1.002726704941795, curl_start_s=1.0012767477666893, curl_s=0.866882331022625, wrist_flex=0.611,
        spread=0.2004431710445611, lift=-0.7463699012928319, lift_start_s=3.3964157002914783,
        lift_s=1.0744389879314333, turn=-0.05889636773747792, turn_start_s=4.065365390224746,
        turn_s=0.4565585165929792, lf_cup=0.002453114731114696)),
    (45.0, Strategy(
        wrist_dev=-0.10166616073480653, thumb_opp=1.0277123621927564, thumb_flex=1.100448716413267,
        thumb_j1=0.524, thumb_j0=-0.5005242616824399, thumb_s=1.7371506626319744, curl_mcp=1.5020461190689944,
        curl_pip=1.571, curl_start_s=1.2335149915679486, curl_s=0.5281136854802604,
        wrist_flex=-0.009315993195043927, spread=0.3, lift=-0.09878436100727371, lift_start_s=4.0, lift_s=0.5,
        turn=-0.2723338392651935, turn_start_s=2.313688672832907, turn_s=0.44999999999999996,
        lf_cup=0.46517616072549456,
        regrasp_start_s=5.87777676396946, regrasp_s=0.7913355339801909, open_mcp=0.28957757113839255,
        open_pip=0.8811130123447862, thumb2_opp=-0.32460858413374905, thumb2_flex=1.2241582177538743,
        close_s=0.7364728062317691, close_mcp=1.3357178081921357, close_pip=1.2496675627704654,
        turn2=-0.13774236238882923, turn2_start_s=4.308125787763237, turn2_s=0.2,
        gait_tilt=-0.03311238625054914, gait_stagger_s=0.3223732855502319)),
    (63.0, Strategy(
        wrist_dev=-0.524, thumb_opp=-0.6053706434725172, thumb_flex=0.6742405706716279,
        thumb_j1=0.223317987050873, thumb_j0=-0.6366341615223182, thumb_s=0.4308413259352251,
        curl_mcp=0.8837181366514326, curl_pip=0.5424104895147516, curl_start_s=0.08737478886135867,
        curl_s=1.4261329477383309, wrist_flex=0.611, spread=-0.294063579150813, lift=-0.5536996795368413,
        lift_start_s=3.975863227284518, lift_s=0.713744492106404, turn=0.2768773835376349,
        turn_start_s=3.2943100619237975, turn_s=0.9524742091494013, lf_cup=0.0272191274809956,
        regrasp_start_s=2.936358559633712, regrasp_s=0.2, open_mcp=0.5410712253656759,
        open_pip=0.33636911084924737, thumb2_opp=1.047, thumb2_flex=0.3942598849719148,
        close_start_s=4.440551978133436, close_s=0.5286842038179009, close_mcp=1.0949689448798194,
        close_pip=0.6574865898339806, turn2=-0.65, turn2_start_s=4.358745199407875,
        turn2_s=0.7649514176433584, roll=-0.6, roll_start_s=4.55, roll_s=0.5)),
    (81.0, Strategy(
        wrist_dev=-0.49121149624945576, thumb_opp=-0.5143847792077475, thumb_flex=1.309,
        thumb_j1=0.09813821850493372, thumb_j0=-1.2403227043516192, thumb_s=0.3,
        curl_mcp=0.42340776667403257, curl_pip=0.5423627634857189, curl_start_s=0.05899012139934187,
        curl_s=0.964290111371581, wrist_flex=0.41234843078431044, spread=-0.20719829055085143,
        lift=-0.7373173887158713, lift_start_s=4.0, lift_s=0.5557965582642983, turn=0.4292846929860766,
        turn_start_s=2.0, turn_s=0.8751768611149239, lf_cup=0.11267056186255071,
        regrasp_start_s=1.1452505738427385, regrasp_s=1.2777388130982186, open_mcp=0.7513082718411856,
        open_pip=0.14394742737883165, thumb2_opp=0.02132367185931422, thumb2_flex=0.0,
        close_start_s=5.517999422767897, close_s=0.2, close_mcp=1.2, close_pip=0.5564812522615402,
        turn2=-0.479123104945573, turn2_start_s=4.953404396921426, turn2_s=0.43047836071594525,
        gait_tilt=-0.02280744791804512, gait_stagger_s=1.0, roll=-0.5701020024978404,
        roll_start_s=4.38775942949988, roll_s=0.5292372697232093)),
)
"""Strategies practised at other headings (deg), found by `adroit_learner_node.demo.practice`
(a (1+1) evolution search over the `Strategy` parameters against the MuJoCo driver): first
at the exact heading, then for robustness at nearby headings, then scoring the open-loop
replay of the demonstration with initial-state noise, and last under the teleop at five
headings over the cell with initial-state noise (docs/pickup.md); the one at 63 deg by CMA-ES
first (``--method cma --held``) and last by ``--method cell``, those at 45 and 81 deg by the (1+1) search with ``--held``
(at 45 deg last by ``--method cell``). The
values are kept to full precision: contact makes the outcome sensitive to the last digits."""
STRATEGIES: tuple[tuple[float, Strategy], ...] = tuple(sorted(((0.0, FRONT), (15.0, TURNED)) + PRACTISED))
"""(heading in deg a strategy was practised at, strategy), by heading."""


def heading_distance_deg(a_deg: float, b_deg: float) -> float:
    """Angle between two tube headings, deg, in [0, 90]: a tube has no front, so headings
    180 deg apart are the same tube (89 deg and -89 deg are 2 deg apart)."""
    d = (a_deg - b_deg) % 180.0
    return min(d, 180.0 - d)


def strategy_for(object_yaw_rad: float) -> Strategy:
    """The strategy a person would choose on seeing the tube at this heading: the one they
    practised at the nearest heading, the tube having no front (`heading_distance_deg`;
    ties: the lower heading)."""
    deg = math.degrees(object_yaw_rad)
    return min(STRATEGIES, key=lambda entry: (heading_distance_deg(entry[0], deg), entry[0]))[1]


def _ramp(t: float, start: float, duration: float) -> float:
    """0 before `start`, 1 after `start + duration`, linear between."""
    return float(np.clip((t - start) / duration, 0.0, 1.0)) if duration > 0 else float(t >= start)


@dataclass(frozen=True)
class ScriptedOperator:
    """Glove angles over time for a pickup of a tube seen at `object_yaw_rad`.

    Attributes:
        object_yaw_rad: the tube's initial heading as the person sees it, rad.
        strategy: how to pick it up (default: `strategy_for` the heading).
        duration_s: length of the demonstration, s.
    """

    object_yaw_rad: float
    strategy: Strategy | None = None
    duration_s: float = DEMO_DURATION_S

    def __post_init__(self) -> None:
        if self.strategy is None:
            object.__setattr__(self, "strategy", strategy_for(self.object_yaw_rad))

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


@dataclass(frozen=True)
class DemoTrajectory:
    """A demonstration on the controller's grid, from a recording or in-process.

    Field names follow `adroit_learner_node.demo.loader.Demonstration`.

    Attributes:
        x: (T+1, layout.dim) states.
        u: (T, 40) valve commands.
        q_hat: (T+1, 24) the hand's joint angles, rad (the shaping cost's target).
        dt: grid period, s.
        object_yaw_rad: the tube's initial heading, rad.
        layout: the state layout of x.
        glove: (T+1, 24) glove angles, rad, or None.
        source: where it came from (a file name, or "in-process").
    """

    x: np.ndarray
    u: np.ndarray
    q_hat: np.ndarray
    dt: float
    object_yaw_rad: float
    layout: StateLayout = HAND_OBJECT
    glove: np.ndarray | None = None
    source: str = "in-process"
    meta: Mapping[str, str] = field(default_factory=dict)

    @property
    def T(self) -> int:
        return len(self.u)

    def trimmed(self, horizon: int) -> DemoTrajectory:
        """The first `horizon` steps."""
        if not 1 <= horizon <= self.T:
            raise ValueError(f"horizon: expected 1..{self.T}, got {horizon}")
        glove = None if self.glove is None else self.glove[:horizon + 1]
        return replace(self, x=self.x[:horizon + 1], u=self.u[:horizon], q_hat=self.q_hat[:horizon + 1],
                       glove=glove)


def pickup_sim_params(object_yaw_rad: float) -> dict[str, object]:
    """The sim parameters of the pickup scene with the tube at `object_yaw_rad`."""
    return {names.PARAM_SCENE: "pickup", names.PARAM_INITIAL_YAW: float(object_yaw_rad)}


def demonstrate(object_yaw_rad: float, operator: ScriptedOperator | None = None,
                sim_overrides: Mapping[str, object] | None = None, init_seed: int = 0,
                init_noise_fraction: float = 0.0) -> DemoTrajectory:
    """The scripted operator's demonstration on an in-process MuJoCo driver.

    Step k: the hand's frame x_k, the teleop command u_k = teleop(q_k, q^c(t_k), qdot_k)
    held for one control period, as the lockstep graph (sim + teleop + operator) runs it.
    The driver is reset to draw 0 of `init_seed` (initial state and sensor noise), as the
    sim node's first reset after its ``initial_state.*`` parameters are set, so a lockstep
    recording (`record_scripted`) of the same heading and seed gives the same trajectory.
    """
    from adroit_learner_node.inprocess import sim_parameter_values
    from adroit_learner_node.sample_source import EpisodeRequest
    from adroit_policy_node.teleop import TeleopMapping
    from adroit_sim_node import node_params
    from adroit_sim_node.driver import resolve_driver
    from adroit_sim_node.model import tendon_jacobian

    operator = operator or ScriptedOperator(object_yaw_rad)
    request = EpisodeRequest(0, 0.0, init_seed, init_noise_fraction, object_yaw_rad)
    values = sim_parameter_values({**pickup_sim_params(object_yaw_rad), **(sim_overrides or {})}, request)
    driver = resolve_driver(values[names.PARAM_DRIVER])()
    driver.configure(node_params.build_config(values))
    driver.activate()
    driver.reset(node_params.initial_state(values, draw=0))
    try:
        return play_demonstration(driver, operator, TeleopMapping(tendon_jacobian()), object_yaw_rad)
    finally:
        driver.deactivate()


def play_demonstration(driver, operator: ScriptedOperator, mapping, object_yaw_rad: float) -> DemoTrajectory:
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
                          dt=CONTROL_PERIOD_S, object_yaw_rad=float(object_yaw_rad), glove=np.array(gloves))
