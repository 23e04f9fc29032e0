"""The policy node's state machine, free of ROS: policies, episodes, commands, counters.

`PolicySession` is everything the controller node decides; the node
(`adroit_policy_node.policy_node`) only declares parameters, decodes messages,
runs timers and publishes. The session

* holds the active `Controller` and a pending one (a policy that arrives during
  an episode is adopted when the episode ends);
* begins an episode, or says why not (`refusal`): one at a time, a policy must
  be there, its horizon must cover ``episode.ticks``;
* assembles sensor frames (`on_message`) and answers them: in lockstep each
  complete frame of an episode gets exactly one command, the final frame x_T is
  recorded, not answered, and outside an episode the newest frame is kept as
  the next episode's x_0; in realtime each `tick` sends a command computed on
  the newest frame, or `SAFE_COMMAND` outside an episode or when a stream is
  stale (which also ends a running episode with a fault);
* ends an episode with its `Sample` or a fault (a non-finite policy output, a
  stale sensor, a lockstep frame that does not come: `watchdog`);
* counts what happened and reports it as diagnostic values (`status`).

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

from adroit_msgs_py import names
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.payloads import Sample
from adroit_msgs_py.policy_payloads import Policy
from adroit_policy_node.controller import Controller, PolicyRefused, check_horizon
from adroit_policy_node.episode import SAFE_COMMAND, EpisodeConfig, EpisodeRunner, Frame, PolicyFault
from adroit_policy_node.factory import build_controller
from adroit_policy_node.frames import FrameAssembler
from adroit_policy_node.noise import DEFAULT_SIGMA_STEPS
from adroit_policy_node.schedule import FrameSyncedSchedule

PARAM_POLICY_FILE = "policy_file"
"""The node's parameter naming a policy file loaded at start-up (named in a refusal)."""
FRESH_SEED = -1
"""``episode.noise_seed`` = -1 draws a fresh seed per episode (recorded in the sample's meta)."""
INT_MAX = 2**62
STATS_WINDOW = 2000
"""Ticks kept for the timing statistics reported on /diagnostics."""
LOG_THROTTLE_S = 1.0
"""Repeated warnings of one kind (malformed message, stale sensors, blocked command) are logged
at most once per this many seconds."""


def episode_config(ticks: int, noise_seed: int, noise_scale: float,
                   noise_sigma: float = DEFAULT_SIGMA_STEPS) -> EpisodeConfig:
    """The `EpisodeConfig` of the node's ``episode.*`` parameters; `FRESH_SEED` draws a new seed."""
    seed = int(np.random.SeedSequence().entropy % INT_MAX) if noise_seed == FRESH_SEED else noise_seed
    return EpisodeConfig(ticks=ticks, noise_seed=seed, noise_scale=noise_scale, noise_sigma=noise_sigma)


def summary(sample_id: str | None, fault: str | None, ticks: int, wall_s: float) -> dict:
    """The ``run_episode`` answer: what was recorded, or why not."""
    return {"sample_id": sample_id, "ticks": ticks, "wall_s": round(wall_s, 6), "fault": fault}


def _ignore(*args) -> None:
    return None


@dataclass
class SessionOutputs:
    """Where the session's results go (each default ignores them).

    Attributes:
        command: sends a valve command (du,); raises ValueError to refuse it (a non-finite value).
        sample: publishes the `Sample` of a completed episode; may raise ValueError.
        activated: a policy became the active one (the node sets ``policy_version``).
        log: ``(level, message)`` with level ``"info"``, ``"warning"`` or ``"error"``.
    """

    command: Callable[[np.ndarray], None] = _ignore
    sample: Callable[[Sample], None] = _ignore
    activated: Callable[[Controller], None] = _ignore
    log: Callable[[str, str], None] = _ignore


@dataclass
class Episode:
    """One requested episode; `runner` exists once its first frame is there.

    `on_end` is called once, with the episode, when it ends (sample published or fault set).
    """

    config: EpisodeConfig
    controller: Controller
    sample_id: str
    started_s: float
    last_progress_s: float
    on_end: Callable[[Episode], None] = _ignore
    runner: EpisodeRunner | None = None
    fault: str | None = None
    published_sample: bool = False

    @property
    def ticks(self) -> int:
        """Commands issued so far."""
        return self.runner.t if self.runner is not None else 0

    def summary(self, now_s: float) -> dict:
        """The ``run_episode`` answer of this (ended) episode."""
        return summary(self.sample_id if self.published_sample else None, self.fault, self.ticks,
                       now_s - self.started_s)


@dataclass
class Counters:
    """What the session has seen and done, reported on /diagnostics."""

    malformed: dict[str, int] = field(default_factory=dict)
    stale_ticks: int = 0
    policies_accepted: int = 0
    policies_refused: int = 0
    last_refusal: str = ""
    episodes: int = 0
    faults: int = 0
    last_fault: str = ""
    non_finite_blocked: int = 0
    commands: int = 0


@dataclass(frozen=True)
class Status:
    """The session's diagnostic status: `warn` if anything went wrong since the start."""

    warn: bool
    message: str
    values: dict[str, str]


class PolicySession:
    """The controller's episodes and policies; see the module docstring.

    Args:
        layout: the state layout frames are assembled in and policies are checked against.
        timing: ``names.TIMING_LOCKSTEP`` or ``names.TIMING_REALTIME``.
        outputs: where commands, samples, activations and log lines go.
        meta: recorded in every sample's meta (e.g. layout, timing, node name).
        schedule: realtime only: ticks phase-locked to frames (`on_message` ticks when it says so).
        max_sensor_age_s: realtime: the current staleness limit (s), read on each tick.
        clock: monotonic seconds.
    """

    def __init__(self, layout: StateLayout, timing: str, outputs: SessionOutputs | None = None,
                 meta: Mapping[str, str] | None = None, schedule: FrameSyncedSchedule | None = None,
                 max_sensor_age_s: Callable[[], float] = lambda: 0.1,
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

        Reads no session state, so it may run outside the owner's lock."""
        controller = build_controller(policy, self.layout)
        check_horizon(controller, ticks)
        return controller

    def refuse_policy(self, reason: str) -> None:
        """A policy that could not be decoded or validated: counted, the previous one kept."""
        self.counters.policies_refused += 1
        self.counters.last_refusal = reason
        self.out.log("error", f"policy refused, keeping the previous one: {reason}")

    def accept_policy(self, controller: Controller) -> None:
        """A validated policy from the topic: active now, or after the running episode."""
        self.counters.policies_accepted += 1
        if self.episode is None:
            self.activate(controller)
        else:
            self.pending = controller  # between episodes only: adopted when this one ends
            self.out.log("info", f"policy v{controller.version} queued until the episode ends")

    def activate(self, controller: Controller) -> None:
        """Make `controller` the active policy (no episode running)."""
        self.controller, self.pending = controller, None
        self.out.activated(controller)

    # ------------------------------------------------------------- episodes
    def refusal(self, ticks: int) -> str | None:
        """Why an episode of `ticks` steps cannot start now, or None."""
        if self.episode is not None:
            return f"refused: episode {self.episode.sample_id} is running; one episode at a time"
        if self.controller is None:
            return f"refused: no policy yet (publish one on {names.POLICY} or set {PARAM_POLICY_FILE})"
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
            self._log_throttled("blocked", "error", f"command not sent: {err}")
            return
        self.counters.commands += 1

    def _end(self, episode: Episode, sample_frame: Frame | None = None, fault: str | None = None) -> None:
        """Close the episode: publish its sample or record its fault, then adopt a pending policy."""
        if fault is None:
            try:
                self.out.sample(episode.runner.finish(sample_frame))
                episode.published_sample = True
            except ValueError as err:
                fault = f"sample not recorded: {err}"
        if fault is not None:
            episode.fault = fault
            self.counters.faults += 1
            self.counters.last_fault = fault
            self.out.log("error", f"episode {episode.sample_id}: {fault}")
        self.episode = None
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
        self.counters.malformed[stream] += 1
        self._log_throttled("malformed", "warning", f"dropped malformed {stream} message: {reason}")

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
        if stale:
            self._on_stale(stale)
        else:
            self._realtime_step()
        self._stats["compute"].append(self._clock() - start_s)
        if not stale:
            self._stats["age"].append(self._clock() - self.assembler.latest_received_s())

    def _on_stale(self, stale: tuple[str, ...]) -> None:
        self.counters.stale_ticks += 1
        self._send(SAFE_COMMAND)
        reason = f"stale sensors: {list(stale)} older than {names.PARAM_MAX_SENSOR_AGE}"
        self._log_throttled("stale", "warning", f"{reason}; sending the safe command")
        if self.episode is not None:
            self._end(self.episode, fault=reason)

    def _realtime_step(self) -> None:
        episode = self.episode
        if episode is None:
            self._send(SAFE_COMMAND)
            return
        try:
            frame = self.assembler.latest_frame()
        except (KeyError, ValueError) as err:
            self._send(SAFE_COMMAND)
            self._end(episode, fault=f"no usable frame: {err}")
            return
        self._answer(episode, frame)
        if self.episode is None:
            self._send(SAFE_COMMAND)  # ended (final frame recorded, or a fault): hold

    # ---------------------------------------------------------- diagnostics
    def _log_throttled(self, kind: str, level: str, message: str) -> None:
        now = self._clock()
        last = self._logged_s.get(kind)
        if last is None or now - last >= LOG_THROTTLE_S:
            self._logged_s[kind] = now
            self.out.log(level, message)

    def status(self) -> Status:
        """The diagnostic values (all strings), whether to warn, and the message."""
        c = self.counters
        active = self.controller
        values = {
            "timing": self.timing, "state_layout": self.layout.name,
            "policy_kind": active.kind if active else "none",
            "policy_version": str(active.version if active else -1),
            "pending_policy_version": str(self.pending.version) if self.pending else "none",
            "episode_running": str(self.episode is not None), "episodes": str(c.episodes),
            "commands": str(c.commands), "stale_ticks": str(c.stale_ticks),
            "stale_streams": ",".join(self.stale_now),
            "policies_accepted": str(c.policies_accepted), "policies_refused": str(c.policies_refused),
            "last_refusal": c.last_refusal, "faults": str(c.faults), "last_fault": c.last_fault,
            "non_finite_blocked": str(c.non_finite_blocked),
            "partial_frames": str(self.assembler.partial_frames),
            **({"synced_ticks": str(self.schedule.synced_ticks),
                "fallback_ticks": str(self.schedule.fallback_ticks)} if self.schedule else {}),
            **{f"malformed.{s}": str(n) for s, n in c.malformed.items()},
            **self._timing_values(),
        }
        problems = c.faults or c.policies_refused or sum(c.malformed.values()) or c.stale_ticks
        return Status(warn=bool(problems), message=c.last_fault or c.last_refusal or "ok", values=values)

    def _timing_values(self) -> dict[str, str]:
        out = {}
        for key, samples in self._stats.items():
            if samples:
                p50, p99 = np.percentile(np.array(samples), [50, 99])
                out[f"{key}_p50_ms"], out[f"{key}_p99_ms"] = f"{p50 * 1e3:.3f}", f"{p99 * 1e3:.3f}"
        return out
