"""One episode of the controller, free of ROS: frames in, valve commands out, a `Sample` at the end.

The policy node feeds it the frames it assembles from the sensor topics; the
learner's in-process sample source feeds it driver readings (`frame_from_reading`).
Both therefore execute and record exactly the same thing:

    u_t = clip(mean_t(x_t) + noise_scale * chol_t @ eps_t, -1, 1),   t = 0 .. T-1

with eps = `smoothed_noise(noise_seed, T, du, noise_sigma)` drawn before the
first step. The recorded action is this clipped u_t, the value sent to the
valves, so the sample never claims a command the hand did not receive (the
number of clipped elements is in ``meta["clipped"]``). The sample holds the
T+1 frames x_0 .. x_T: frame T is the response to u_{T-1} and is not answered.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from adroit_msgs_py.layout import COMMAND_LIMIT, N_CYLINDERS, StateLayout
from adroit_msgs_py.payloads import Sample
from adroit_msgs_py.stamps import NS_PER_S
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_sim_node.driver import SENSOR_JOINT_EFFORT, SENSOR_OBJECT_POSE, SENSOR_TOUCH

from adroit_policy_node.controller import Controller, EpisodeController, check_sensors
from adroit_policy_node.noise import DEFAULT_SIGMA_STEPS, smoothed_noise

SAFE_COMMAND = np.zeros(N_CYLINDERS)
"""All valves closed: chamber pressures, hence tendon forces and posture, hold.

Sent (realtime) whenever sensors are stale, before the first episode, and for
``post_episode.vent_after_s`` after an episode (`PostEpisodeValves`): venting at
once would drop the pre-tension the sim's reset established for an episode that
follows at once; the sim's own command watchdog still vents if commands stop.
"""
SAFE_COMMAND.setflags(write=False)
VENT_COMMAND = np.full(N_CYLINDERS, -COMMAND_LIMIT)
"""Every valve open to exhaust: the chambers empty, the tendons go slack. The state a hand is
left in between episodes once the hold is over (`PostEpisodeValves`)."""
VENT_COMMAND.setflags(write=False)

OBS_TACTILE = "tactile"
"""(21,) touch normal forces N, `TOUCH_SITE_NAMES` order."""
OBS_JOINT_EFFORT = "joint_effort"
"""(24,) joint efforts N*m, `JOINT_NAMES` order."""
OBS_TENDON_FORCE = "tendon_force"
"""(40,) tendon forces N, `CYLINDER_NAMES` order. Always recorded."""
OBS_MARKERS = "markers"
"""(6,) the two mocap marker positions m, flattened; object layouts only."""
OBSERVATION_SENSORS = {OBS_TACTILE: SENSOR_TOUCH, OBS_JOINT_EFFORT: SENSOR_JOINT_EFFORT,
                       OBS_MARKERS: SENSOR_OBJECT_POSE}
"""The optional sensor group each observation comes from; a hand without it records no such observation."""


def observation_names(layout: StateLayout) -> tuple[str, ...]:
    """The observations a frame of `layout` carries when the hand measures every sensor, in recording order."""
    base = (OBS_TACTILE, OBS_JOINT_EFFORT, OBS_TENDON_FORCE)
    return base + ((OBS_MARKERS,) if layout.has_object else ())


@dataclass(frozen=True)
class Frame:
    """One complete sensor frame.

    Attributes:
        stamp_ns: frame time, ns (sim time in lockstep).
        x: (dx,) state vector of the layout.
        observations: by name, see `observation_names`; those of sensors the hand lacks are left out.
    """

    stamp_ns: int
    x: np.ndarray
    observations: Mapping[str, np.ndarray] = field(default_factory=dict)


def frame_from_reading(reading, layout: StateLayout) -> Frame:
    """A `Frame` from a hand driver's reading (adroit_sim_node.driver.HandReading).

    A field the driver does not measure (None) is left out of the observations."""
    fields = {OBS_TACTILE: reading.touch_n, OBS_JOINT_EFFORT: reading.joint_effort,
              OBS_TENDON_FORCE: reading.tendon_force_n}
    if layout.has_object:
        fields[OBS_MARKERS] = None if reading.markers is None else np.asarray(reading.markers).reshape(-1)
    obs = {name: np.asarray(value, dtype=np.float64) for name, value in fields.items() if value is not None}
    return Frame(stamp_ns=int(reading.stamp_ns), x=reading.state(layout), observations=obs)


@dataclass(frozen=True)
class EpisodeConfig:
    """What one episode runs.

    Attributes:
        ticks: number of commands T (>= 1).
        noise_seed: seed of the exploration noise (>= 0).
        noise_scale: multiplies chol_t @ eps_t; 0 turns exploration off.
        noise_sigma: smoothing kernel standard deviation in steps.
    """

    ticks: int = 100
    noise_seed: int = 0
    noise_scale: float = 1.0
    noise_sigma: float = DEFAULT_SIGMA_STEPS

    def __post_init__(self) -> None:
        if self.ticks < 1:
            raise ValueError(f"ticks: expected >= 1, got {self.ticks}")
        if self.noise_seed < 0:
            raise ValueError(f"noise_seed: expected >= 0, got {self.noise_seed}")
        if not (np.isfinite(self.noise_scale) and self.noise_scale >= 0.0):
            raise ValueError(f"noise_scale: expected a finite value >= 0, got {self.noise_scale}")
        if not (np.isfinite(self.noise_sigma) and self.noise_sigma >= 0.0):
            raise ValueError(f"noise_sigma: expected a finite value >= 0, got {self.noise_sigma}")


FRESH_SEED = -1
"""``episode.noise_seed`` = -1 draws a fresh seed per episode (recorded in the sample's meta)."""
INT_MAX = 2**62


def episode_config(ticks: int, noise_seed: int, noise_scale: float,
                   noise_sigma: float = DEFAULT_SIGMA_STEPS) -> EpisodeConfig:
    """The `EpisodeConfig` of the node's ``episode.*`` parameters; `FRESH_SEED` draws a new seed."""
    seed = int(np.random.SeedSequence().entropy % INT_MAX) if noise_seed == FRESH_SEED else noise_seed
    return EpisodeConfig(ticks=ticks, noise_seed=seed, noise_scale=noise_scale, noise_sigma=noise_sigma)


class PostEpisodeValves:
    """Realtime: the command outside an episode. `SAFE_COMMAND` before the first episode and for
    `vent_after_s()` after the last one ended (or after a client prepared the next one: `hold`),
    then `VENT_COMMAND` until the next episode, so a hand is never left holding the pressures of
    an episode's last command indefinitely.

    Venting after the hold is safe for what comes next: the next episode's reset restores the
    pressures (the sim's driver or homing reset sets the pre-tension again), and a client that
    prepares an episode (new policy, ``episode.*`` parameters) re-arms the hold, so the reset's
    pre-tension is not vented away before ``run_episode`` starts.
    """

    def __init__(self, vent_after_s: Callable[[], float], clock: Callable[[], float]):
        self._vent_after_s = vent_after_s
        self._clock = clock
        self._held_since: float | None = None

    def hold(self) -> None:
        """An episode ended, or the next is being prepared: hold for `vent_after_s` from now."""
        self._held_since = self._clock()

    def prepare(self) -> None:
        """A client prepares an episode: hold again, once any episode has run (before, it holds anyway)."""
        if self._held_since is not None:
            self.hold()

    @property
    def venting(self) -> bool:
        return self._held_since is not None and self._clock() - self._held_since >= self._vent_after_s()

    def command(self) -> np.ndarray:
        return VENT_COMMAND if self.venting else SAFE_COMMAND


class PolicyFault(RuntimeError):
    """The policy produced an unusable command; the episode stops and nothing is sent."""


class EpisodeRunner:
    """Runs one episode of `controller`: `act` on frames 0..T-1, then `finish` on frame T."""

    def __init__(self, controller: Controller, config: EpisodeConfig, sample_id: str,
                 meta: Mapping[str, str] | None = None):
        self.controller = controller
        self.config = config
        self.sample_id = sample_id
        self._meta = {"policy_kind": controller.kind, "policy_version": str(controller.version),
                      "ticks": str(config.ticks), "noise_seed": str(config.noise_seed),
                      "noise_scale": repr(config.noise_scale), "noise_sigma": repr(config.noise_sigma),
                      **(meta or {})}
        # Drawn in advance, as the paper does, so the noise of a seed is one fixed sequence.
        self.noise = (smoothed_noise(config.noise_seed, config.ticks, controller.du, config.noise_sigma)
                      if config.noise_scale > 0.0 else None)
        self._episode: EpisodeController | None = None
        self._frames: list[Frame] = []
        self._actions: list[np.ndarray] = []
        self._clipped = 0

    @property
    def t(self) -> int:
        """Number of commands issued so far."""
        return len(self._actions)

    @property
    def needs_final_frame(self) -> bool:
        """All T commands are out; the next frame is x_T."""
        return self.t == self.config.ticks

    def act(self, frame: Frame) -> np.ndarray:
        """The command (du,) for frame t; raises PolicyFault (and sends nothing) if it is not finite."""
        if self.needs_final_frame:
            raise RuntimeError(f"episode {self.sample_id}: all {self.config.ticks} commands issued; call finish")
        t = self.t
        if self._episode is None:
            self._episode, selection = self.controller.start_episode(frame.x, frame.observations)
            self._meta.update(selection)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported by _check
            u = np.asarray(self._episode.mean(t, frame.x, frame.observations), dtype=np.float64)
            if self.noise is not None:
                u = u + self.config.noise_scale * (self._episode.chol(t) @ self.noise[t])
        self._check(t, u)
        clipped = np.clip(u, -COMMAND_LIMIT, COMMAND_LIMIT)
        self._clipped += int(np.count_nonzero(clipped != u))
        self._frames.append(frame)
        self._actions.append(clipped)
        return clipped

    def _check(self, t: int, u: np.ndarray) -> None:
        if u.shape != (self.controller.du,):
            raise PolicyFault(f"step {t}: expected {self.controller.du} actions, got shape {u.shape}")
        bad = np.flatnonzero(~np.isfinite(u))
        if bad.size:
            raise PolicyFault(
                f"{self.controller.kind} v{self.controller.version} step {t}: non-finite command "
                f"at {bad.size} valve(s), first index {int(bad[0])} ({u[bad[0]]})"
            )

    def finish(self, frame: Frame) -> Sample:
        """The recorded `Sample`, given the final frame x_T."""
        if not self.needs_final_frame:
            raise RuntimeError(f"episode {self.sample_id}: {self.t} of {self.config.ticks} commands issued")
        frames = [*self._frames, frame]
        # Only what every frame carries (a hand described anew mid-episode may drop a sensor).
        obs_names = [n for n in frames[0].observations if all(n in f.observations for f in frames)]
        return Sample(
            states=np.stack([f.x for f in frames]),
            actions=np.stack(self._actions),
            stamps=np.array([f.stamp_ns for f in frames], dtype=np.float64) / NS_PER_S,
            sample_id=self.sample_id,
            observations={name: np.stack([f.observations[name] for f in frames]) for name in obs_names},
            meta={**self._meta, "clipped": str(self._clipped)},
        )


def summary(sample_id: str | None, fault: str | None, ticks: int, wall_s: float) -> dict:
    """The ``run_episode`` answer: what was recorded, or why not."""
    return {"sample_id": sample_id, "ticks": ticks, "wall_s": round(wall_s, 6), "fault": fault}




def _ignore(*args) -> None:
    return None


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


def run_driver_episode(driver, controller: Controller, layout: StateLayout, config: EpisodeConfig,
                       sample_id: str, control_period_s: float = CONTROL_PERIOD_S,
                       meta: Mapping[str, str] | None = None) -> Sample:
    """One episode on a simulated hand driver in this process, as the lockstep graph runs it.

    `driver` is an active `adroit_sim_node.driver.HandDriver` that supports
    `step`, already reset to the episode's initial state. Each command is held
    for `control_period_s` (rounded to whole physics steps), as the lockstep sim
    node does. Raises PolicyRefused if the policy reads a sensor the driver does
    not measure, PolicyFault if it emits a non-finite command.
    """
    check_sensors(controller, layout, driver.capabilities())
    steps = round(control_period_s / driver.physics_dt_s)
    if steps < 1:
        raise ValueError(f"control period {control_period_s} s is shorter than a physics step")
    runner = EpisodeRunner(controller, config, sample_id, meta)
    frame = frame_from_reading(driver.read(), layout)
    while not runner.needs_final_frame:
        driver.write(runner.act(frame))
        driver.step(steps)
        frame = frame_from_reading(driver.read(), layout)
    return runner.finish(frame)
