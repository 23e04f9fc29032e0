"""The policy node's state machine, free of ROS: policies, episodes, commands, counters.

`PolicySession` is everything the controller node decides; the node
(`adroit_policy_node.policy_node`) only declares parameters, decodes messages,
runs timers and publishes. The session

* holds the active `Controller` and a pending one (a policy that arrives during
  an episode is adopted when the episode ends);
* begins an episode, or says why not (`refusal`): one at a time, a policy must
  be there (the version asked, if any), its horizon must cover ``episode.ticks``;
* assembles sensor frames (`on_message`) and answers them: in lockstep each
  complete frame of an episode gets exactly one command, the final frame x_T is
  recorded, not answered, and the newest frame outside an episode is the next
  x_0; in realtime each `tick` sends a command on the newest frame, or
  `SAFE_COMMAND` when a stream is stale (which also ends a running episode);
  between episodes it holds, then vents (`PostEpisodeValves`);
* ends an episode with its `Sample`, a fault (a non-finite policy output, a
  stale sensor, a lockstep frame that does not come: `watchdog`) or a `cancel`;
* follows what the hand measures (`set_hand`, from the sim's hand_info): the
  streams a frame needs, the observations it records, which policies can run;
* counts what happened and reports it as diagnostic values, with a level that
  follows the current problems (`status`, `adroit_policy_node.health`).

What to publish leaves through `SessionOutputs`, a set of callbacks. The
session holds no lock; its owner serializes the calls (the node's lock).
"""

from __future__ import annotations

import time
import uuid
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.payloads import Sample
from adroit_msgs_py.policy_payloads import Policy
from adroit_sim_node.driver import Capabilities

from adroit_msgs_py import names
from adroit_policy_node.controller import (
    Controller,
    PolicyRefused,
    check_horizon,
    check_sensors,
)
from adroit_policy_node.episode import (
    SAFE_COMMAND,
    VENT_COMMAND,
    Episode,
    EpisodeConfig,
    EpisodeRunner,
    Frame,
    PolicyFault,
    PostEpisodeValves,
)
from adroit_policy_node.factory import build_controller
from adroit_policy_node.frames import FrameAssembler, layout_problem
from adroit_policy_node.health import LEVEL_ERROR, LEVEL_WARN, Health, Status
from adroit_policy_node.schedule import FrameSyncedSchedule

PARAM_POLICY_FILE = "policy_file"
"""The node's parameter naming a policy file loaded at start-up (named in a refusal)."""
DEFAULT_VENT_AFTER_S = 30.0
"""``post_episode.vent_after_s``: the hold after an episode before the valves vent (realtime).
Longer than the sim's longest homing (``homing_timeout_s``, 15 s), so that a hand homed
between episodes is not vented before its next episode starts."""
STATS_WINDOW = 2000
"""Ticks kept for the timing statistics reported on /diagnostics."""
LOG_THROTTLE_S = 1.0
"""Repeated warnings of one kind (malformed message, stale sensors, blocked command) are logged
at most once per this many seconds."""


def _ignore(*args) -> None:
    return None


@dataclass
class SessionOutputs:
    """Where the session's results go (each default ignores them).

    Attributes:
        command: sends a valve command (du,); raises ValueError to refuse it (a non-finite value).
        sample: publishes the `Sample` of a completed episode; may raise ValueError.
        activated: a policy became the active one (the node sets ``policy_version``).
        deactivated: the active policy was dropped, with why (the node sets ``policy_version`` -1).
        log: ``(level, message)`` with level ``"info"``, ``"warning"`` or ``"error"``.
    """

    command: Callable[[np.ndarray], None] = _ignore
    sample: Callable[[Sample], None] = _ignore
    activated: Callable[[Controller], None] = _ignore
    deactivated: Callable[[str], None] = _ignore
    log: Callable[[str, str], None] = _ignore


@dataclass
class Counters:
    """What the session has seen and done, reported on /diagnostics."""

    malformed: dict[str, int] = field(default_factory=dict)
    stale_ticks: int = 0
    policies_accepted: int = 0
    policies_refused: int = 0
    last_refusal: str = ""
    policies_deactivated: int = 0
    episodes: int = 0
    faults: int = 0
    last_fault: str = ""
    canceled: int = 0
    non_finite_blocked: int = 0
    commands: int = 0


class PolicySession:
    """The controller's episodes and policies; see the module docstring.

    Args:
        layout: the state layout frames are assembled in and policies are checked against.
        timing: ``names.TIMING_LOCKSTEP`` or ``names.TIMING_REALTIME``.
        outputs: where commands, samples, activations and log lines go.
        meta: recorded in every sample's meta (e.g. layout, timing, node name).
        schedule: realtime only: ticks phase-locked to frames (`on_message` ticks when it says so).
        max_sensor_age_s: realtime: the current staleness limit (s), read on each tick.
        vent_after_s: realtime: how long (s) the valves hold after an episode before they vent.
        clock: monotonic seconds.
    """

    def __init__(self, layout: StateLayout, timing: str, outputs: SessionOutputs | None = None,
                 meta: Mapping[str, str] | None = None, schedule: FrameSyncedSchedule | None = None,
                 max_sensor_age_s: Callable[[], float] = lambda: 0.1,
                 vent_after_s: Callable[[], float] = lambda: DEFAULT_VENT_AFTER_S,
                 clock: Callable[[], float] = time.monotonic):
        if timing not in names.TIMINGS:
            raise ValueError(f"{names.PARAM_TIMING}: expected one of {names.TIMINGS}, got {timing!r}")
        self.layout = layout
        self.timing = timing
        self.lockstep = timing == names.TIMING_LOCKSTEP
        self.out = outputs or SessionOutputs()
        self.meta = dict(meta or {})
        self.schedule = schedule
        self._max_sensor_age_s = max_sensor_age_s
        self._clock = clock
        self.assembler = FrameAssembler(layout)
        self.counters = Counters(malformed={s: 0 for s in self.assembler.streams})
        self.health = Health(clock)
        self.post_episode = PostEpisodeValves(vent_after_s, clock)
        self.hand: Capabilities | None = None
        """The hand's description (hand_info); None until it arrives: every sensor is assumed."""
        self._deactivation: str | None = None
        self.controller: Controller | None = None
        self.pending: Controller | None = None
        self.episode: Episode | None = None
        self.fresh: Frame | None = None
        """Lockstep: the newest frame not yet used, where the next episode starts."""
        self.stale_now: tuple[str, ...] = ()
        self._stats: dict[str, deque] = {k: deque(maxlen=STATS_WINDOW) for k in ("period", "compute", "age")}
        self._last_tick_s: float | None = None
        self._episode_index = 0
        self._logged_s: dict[str, float] = {}

    @property
    def streams(self) -> tuple[str, ...]:
        """The sensor streams a frame needs."""
        return self.assembler.streams

    # ------------------------------------------------------------- policies
    def validate(self, policy: Policy, ticks: int) -> Controller:
        """The controller of `policy` for episodes of `ticks` steps; ValueError (PolicyRefused) if unfit.

        Reads no session state but the hand's description (replaced whole), so it may run
        outside the owner's lock; `accept_policy` checks the sensors again."""
        controller = build_controller(policy, self.layout)
        check_horizon(controller, ticks)
        hand = self.hand
        if hand is not None:
            check_sensors(controller, self.layout, hand)
        return controller

    def refuse_policy(self, reason: str) -> None:
        """A policy that could not be decoded or validated: counted, the previous one kept."""
        self.counters.policies_refused += 1
        self.counters.last_refusal = reason
        self.health.event("refusal", LEVEL_WARN, f"policy refused: {reason}")
        self.out.log("error", f"policy refused, keeping the previous one: {reason}")

    def accept_policy(self, controller: Controller) -> None:
        """A validated policy from the topic: active now, or after the running episode."""
        reason = self._unfit(controller)
        if reason is not None:
            self.refuse_policy(reason)
            return
        self.counters.policies_accepted += 1
        self.post_episode.prepare()  # a new policy announces the next episode: keep its reset's pressures
        if self.episode is None:
            self.activate(controller)
        else:
            self.pending = controller  # between episodes only: adopted when this one ends
            self.out.log("info", f"policy v{controller.version} queued until the episode ends")

    def activate(self, controller: Controller) -> None:
        """Make `controller` the active policy (no episode running)."""
        self.controller, self.pending = controller, None
        self._deactivation = None
        self.out.activated(controller)

    # ----------------------------------------------------------------- hand
    def set_hand(self, hand: Capabilities) -> None:
        """The hand's description (hand_info): what its driver measures decides the streams a frame
        needs, the observations it records and which policies can run. A queued or active policy
        that reads a sensor the driver lacks is dropped, a running episode of it ends with a fault."""
        changed = frozenset(hand.measures) != self.assembler.measures
        self.hand = hand
        if changed:
            partial = self.assembler.partial_frames
            self.assembler = FrameAssembler(self.layout, hand.measures)
            self.assembler.partial_frames = partial
            self.fresh = None
            for stream in self.assembler.streams:
                self.counters.malformed.setdefault(stream, 0)
        measured = ", ".join(sorted(hand.measures)) or "none of the optional sensors"
        self.out.log("info", f"hand: driver {hand.driver!r} measures {measured}; frames need {list(self.streams)}")
        problem = layout_problem(self.layout, hand)
        self.health.condition("hand", LEVEL_ERROR, problem)
        if problem is not None:
            self.out.log("error", problem)
        if (queued := self._unfit(self.pending)) is not None:
            self.pending = None
            self.out.log("error", f"queued policy dropped: {queued}")
        reason = self._unfit(self.controller)
        episode = self.episode
        if reason is not None:
            self._deactivate(reason)
        if episode is not None and (reason is not None or changed):
            self._end(episode, fault=f"policy deactivated: {reason}" if reason is not None
                      else f"the hand's sensors changed during the episode (driver {hand.driver!r})")

    def _unfit(self, controller: Controller | None) -> str | None:
        """Why the hand cannot serve `controller`, or None (also without a controller or a description)."""
        if controller is None or self.hand is None:
            return None
        try:
            check_sensors(controller, self.layout, self.hand)
        except PolicyRefused as err:
            return str(err)
        return None

    def _deactivate(self, reason: str) -> None:
        self.controller = None
        self._deactivation = reason
        self.counters.policies_deactivated += 1
        self.health.event("deactivated", LEVEL_ERROR, f"policy deactivated: {reason}")
        self.out.log("error", f"policy deactivated: {reason}")
        self.out.deactivated(reason)

    # ------------------------------------------------------------- episodes
    def refusal(self, ticks: int, policy_version: int = -1) -> str | None:
        """Why an episode of `ticks` steps (of policy `policy_version`, -1 for the active one,
        whichever) cannot start now, or None."""
        if self.episode is not None:
            return f"refused: episode {self.episode.sample_id} is running; one episode at a time"
        if self.controller is None and self._deactivation is not None:
            return f"refused: no policy: the last one was deactivated: {self._deactivation}"
        if self.controller is None:
            return f"refused: no policy yet (publish one on {names.POLICY} or set {PARAM_POLICY_FILE})"
        if policy_version >= 0 and self.controller.version != policy_version:
            return f"refused: policy version {policy_version} is not active (active: {self.controller.version})"
        try:
            check_horizon(self.controller, ticks)
        except PolicyRefused as err:
            return f"refused: {err}"
        return None

    def begin(self, config: EpisodeConfig, on_end: Callable[[Episode], None] = _ignore) -> Episode:
        """Start an episode (call `refusal` first); in lockstep it starts on the fresh frame, if any."""
        if self.episode is not None or self.controller is None:
            raise RuntimeError(f"cannot begin an episode: {self.refusal(config.ticks)}")
        now = self._clock()
        self._episode_index += 1
        sample_id = f"{self._episode_index:05d}-{uuid.uuid4().hex[:12]}"
        self.episode = episode = Episode(config, self.controller, sample_id, now, now, on_end)
        self.counters.episodes += 1
        if self.lockstep and self.fresh is not None:
            frame, self.fresh = self.fresh, None
            self._on_lockstep_frame(frame, self._clock())
        return episode

    def _answer(self, episode: Episode, frame: Frame) -> None:
        """Record `frame` in the episode: act on it, or finish with it."""
        if episode.runner is None:
            episode.runner = EpisodeRunner(episode.controller, episode.config, episode.sample_id, self.meta)
        episode.last_progress_s = self._clock()
        if episode.runner.needs_final_frame:
            self._end(episode, sample_frame=frame)
            return
        try:
            u = episode.runner.act(frame)
        except PolicyFault as err:
            # Nothing is sent for this frame; in realtime the tick then holds the safe command.
            self.counters.non_finite_blocked += 1
            self._end(episode, fault=f"policy stopped: {err}")
            return
        self._send(u)

    def _send(self, u: np.ndarray) -> None:
        try:
            self.out.command(u)  # refuses non-finite values: the last guard before the wire
        except ValueError as err:
            self.counters.non_finite_blocked += 1
            self.health.event("blocked", LEVEL_ERROR, f"command not sent: {err}")
            self._log_throttled("blocked", "error", f"command not sent: {err}")
            return
        self.counters.commands += 1

    def cancel(self, episode: Episode, reason: str) -> bool:
        """End `episode` now without its sample if it still runs (a client's cancel: not a fault)."""
        if self.episode is not episode:
            return False
        self.counters.canceled += 1
        self._end(episode, fault=reason, error=False)
        return True

    def _end(self, episode: Episode, sample_frame: Frame | None = None, fault: str | None = None,
             error: bool = True) -> None:
        """Close the episode: publish its sample or record its fault (an `error` unless canceled)."""
        if fault is None:
            try:
                self.out.sample(episode.runner.finish(sample_frame))
                episode.published_sample = True
            except ValueError as err:
                fault = f"sample not recorded: {err}"
        if fault is not None:
            episode.fault = fault
        if fault is not None and error:
            self.counters.faults += 1
            self.counters.last_fault = fault
            self.health.event("fault", LEVEL_ERROR, f"episode {episode.sample_id}: {fault}")
            self.out.log("error", f"episode {episode.sample_id}: {fault}")
        self.episode = None
        # Hold first (SAFE_COMMAND keeps the pressures, for an episode that follows at once); the vent
        # that follows the hold is safe, as the next episode's reset restores the pressures.
        self.post_episode.hold()
        if self.pending is not None:
            self.activate(self.pending)
        episode.on_end(episode)

    def watchdog(self, timeout_s: float) -> None:
        """Lockstep: end the episode with a fault if no frame came for `timeout_s`."""
        episode = self.episode
        if episode is None or self._clock() - episode.last_progress_s <= timeout_s:
            return
        if episode.runner is None:
            self._end(episode, fault=f"no fresh frame within {timeout_s} s (reset the sim first)")
        else:
            self._end(episode, fault=f"stalled: no frame for {timeout_s} s")

    # -------------------------------------------------------------- sensors
    def malformed(self, stream: str, reason: str) -> None:
        """A message of `stream` that could not be used: counted and dropped."""
        self.counters.malformed[stream] = self.counters.malformed.get(stream, 0) + 1
        message = f"dropped malformed {stream} message: {reason}"
        self.health.event("malformed", LEVEL_WARN, message)
        self._log_throttled("malformed", "warning", message)

    def on_message(self, stream: str, stamp_ns: int, values: Mapping[str, np.ndarray], received_s: float) -> None:
        """One decoded sensor message, received at `received_s` (monotonic s)."""
        try:
            frame = self.assembler.add(stream, stamp_ns, values, received_s)
        except ValueError as err:
            self.malformed(stream, f"frame assembly: {err}")
            return
        if frame is None:
            return
        if self.lockstep:
            self._on_lockstep_frame(frame, received_s)
        elif self.schedule is not None and self.schedule.on_frame(received_s):
            self.tick()

    def _on_lockstep_frame(self, frame: Frame, received_s: float) -> None:
        episode = self.episode
        if episode is None:
            self.fresh = frame
            return
        self._answer(episode, frame)
        self._stats["compute"].append(self._clock() - received_s)

    # ------------------------------------------------------------- realtime
    def on_check(self, now_s: float) -> None:
        """Realtime, synced: the fallback check; ticks if no frame came in time."""
        if self.schedule.on_check(now_s):
            self.tick()

    def tick(self) -> None:
        """Realtime: send one command (the policy's, or `SAFE_COMMAND`)."""
        start_s = self._clock()
        if self._last_tick_s is not None:
            self._stats["period"].append(start_s - self._last_tick_s)
        self._last_tick_s = start_s
        stale = self.assembler.stale(start_s, self._max_sensor_age_s())
        self.stale_now = stale
        self.health.condition("stale", LEVEL_WARN, f"stale sensors now: {list(stale)} older than "
                              f"{names.PARAM_MAX_SENSOR_AGE}" if stale else None)
        if stale:
            self._on_stale(stale)
        else:
            self._realtime_step()
        self._stats["compute"].append(self._clock() - start_s)
        if not stale:
            self._stats["age"].append(self._clock() - self.assembler.latest_received_s())

    def _on_stale(self, stale: tuple[str, ...]) -> None:
        self.counters.stale_ticks += 1
        u = SAFE_COMMAND if self.episode is not None else self.post_episode.command()
        self._send(u)
        reason = f"stale sensors: {list(stale)} older than {names.PARAM_MAX_SENSOR_AGE}"
        action = "venting" if u is VENT_COMMAND else "sending the safe command"
        self._log_throttled("stale", "warning", f"{reason}; {action}")
        if self.episode is not None:
            self._end(self.episode, fault=reason)

    def _realtime_step(self) -> None:
        episode = self.episode
        if episode is None:
            self._send(self.post_episode.command())
            return
        try:
            frame = self.assembler.latest_frame()
        except (KeyError, ValueError) as err:
            self._send(SAFE_COMMAND)
            self._end(episode, fault=f"no usable frame: {err}")
            return
        self._answer(episode, frame)
        if self.episode is None:
            self._send(self.post_episode.command())  # ended (x_T recorded, or a fault): hold, or vent at 0 s

    # ---------------------------------------------------------- diagnostics
    def _log_throttled(self, kind: str, level: str, message: str) -> None:
        now = self._clock()
        last = self._logged_s.get(kind)
        if last is None or now - last >= LOG_THROTTLE_S:
            self._logged_s[kind] = now
            self.out.log(level, message)

    def status(self) -> Status:
        """The diagnostic values (all strings), the level of the current problems, and the message."""
        c = self.counters
        active = self.controller
        hand = self.hand
        values = {
            "timing": self.timing, "state_layout": self.layout.name,
            "hand_driver": hand.driver if hand else "unknown (no hand_info yet: every sensor assumed)",
            "hand_measures": ",".join(sorted(hand.measures if hand else self.assembler.measures)),
            "streams": ",".join(self.streams),
            "policy_kind": active.kind if active else "none",
            "active_policy": self._active_policy(),
            "policy_version": str(active.version if active else -1),
            "pending_policy_version": str(self.pending.version) if self.pending else "none",
            "episode_running": str(self.episode is not None), "episodes": str(c.episodes),
            **({} if self.lockstep else {"valves_between_episodes": "vent" if self.post_episode.venting else "hold"}),
            "commands": str(c.commands), "stale_ticks": str(c.stale_ticks),
            "stale_streams": ",".join(self.stale_now),
            "policies_accepted": str(c.policies_accepted), "policies_refused": str(c.policies_refused),
            "last_refusal": c.last_refusal, "policies_deactivated": str(c.policies_deactivated),
            "faults": str(c.faults), "last_fault": c.last_fault, "canceled": str(c.canceled),
            "non_finite_blocked": str(c.non_finite_blocked),
            "partial_frames": str(self.assembler.partial_frames),
            **({"synced_ticks": str(self.schedule.synced_ticks),
                "fallback_ticks": str(self.schedule.fallback_ticks)} if self.schedule else {}),
            **{f"malformed.{s}": str(n) for s, n in c.malformed.items()},
            **self._timing_values(),
        }
        level, message = self.health.current()
        return Status(level=level, message=message, values=values)

    def _active_policy(self) -> str:
        """What the node publishes on ``active_policy``, or why nothing is there."""
        if self.controller is not None:
            return f"{self.controller.kind} v{self.controller.version} (on {names.ACTIVE_POLICY})"
        if self._deactivation is not None:
            return f"none: dropped ({self._deactivation}); nothing on {names.ACTIVE_POLICY}"
        return "none"

    def _timing_values(self) -> dict[str, str]:
        out = {}
        for key, samples in self._stats.items():
            if samples:
                p50, p99 = np.percentile(np.array(samples), [50, 99])
                out[f"{key}_p50_ms"], out[f"{key}_p99_ms"] = f"{p50 * 1e3:.3f}", f"{p99 * 1e3:.3f}"
        return out
