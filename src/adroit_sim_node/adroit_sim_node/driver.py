"""The hand-driver interface, in the manner of a ros2_control hardware component.

A `HandDriver` is what the sim node talks to; the node never knows which driver
runs. Life cycle: ``configure(config)`` (build or connect; reject what cannot be
served, loudly, with `ConfigurationError`) -> ``activate()`` -> ``read()`` /
``write(u)`` (and, for simulations, ``reset(initial)`` / ``step(n)``) ->
``deactivate()``.

The public methods live here and do the checks every driver needs (life-cycle
state, command length, finiteness, clipping); a driver implements the ``on_*``
hooks. Hardware cannot reset itself or advance time on request: such a driver
leaves `supports_reset` / `supports_step` False and the base class raises
`UnsupportedOperation` (a NotImplementedError) naming the driver and the operation.

A driver declares what it offers (`capabilities`): whether it can reset and step,
which optional sensor groups it measures (`SENSOR_GROUPS`; joint positions and
velocities, pressures and tendon forces are always measured), and whether its
stamps are system time or its own simulation time. What it does not measure it
leaves None in its `HandReading`; the node then leaves it out of the messages.
`check_reading` is the one test of a reading against those declarations.

Drivers are chosen by name with `create_driver`: ``mujoco``, ``mock``, an import
path ``package.module:Class``, or the name of an entry point in the group
`ENTRY_POINT_GROUP`. docs/drivers.md is the guide to writing one.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from adroit_msgs_py.layout import N_CYLINDERS, N_JOINTS, N_MARKERS, N_TOUCH, StateLayout
from adroit_msgs_py.state import assemble_state

from adroit_sim_node.mocap import NoiseConfig, estimate_object, noisy
from adroit_sim_node.pneumatics import PneumaticsConfig
from adroit_sim_node.scenes import InitialState, SceneConfig, scene_config

ENTRY_POINT_GROUP = "adroit_sim_node.drivers"
BUILTIN_DRIVERS: dict[str, str] = {
    "mujoco": "adroit_sim_node.mujoco_driver:MujocoDriver",
    "mock": "adroit_sim_node.mock_driver:MockDriver",
}


class DriverError(RuntimeError):
    """Base of the driver errors."""


class ConfigurationError(DriverError, ValueError):
    """The driver cannot serve this configuration (raised by configure)."""


class LifecycleError(DriverError):
    """An operation was called in the wrong life-cycle state."""


class SimulationUnstable(DriverError):
    """The physics diverged (MuJoCo warning or non-finite state); the driver needs a reset."""


class UnsupportedOperation(NotImplementedError):
    """The driver cannot do this operation (e.g. hardware cannot reset itself or step time)."""


class ReadingError(ValueError):
    """A reading breaks the contract (wrong shape, non-finite, a declared sensor missing)."""


SENSOR_JOINT_EFFORT = "joint_effort"
"""Net joint torques: `HandReading.joint_effort`, `joint_states` effort."""
SENSOR_PRESSURE_RATE = "pressure_rate"
"""dp/dt of each cylinder: `HandReading.pressure_rate_kpa_s`, `cylinder_states` velocity."""
SENSOR_TOUCH = "touch"
"""Touch normal forces: `HandReading.touch_n`, the `tactile_states` topic."""
SENSOR_OBJECT_POSE = "object_pose"
"""Motion capture of the object: `HandReading.markers` and `obj_*`, the `mocap/*` topics."""
SENSOR_GROUPS = (SENSOR_JOINT_EFFORT, SENSOR_PRESSURE_RATE, SENSOR_TOUCH, SENSOR_OBJECT_POSE)
"""The optional sensor groups a driver may declare in `HandDriver.measures`."""
GROUP_FIELDS: dict[str, tuple[str, ...]] = {SENSOR_JOINT_EFFORT: ("joint_effort",), SENSOR_PRESSURE_RATE: ("pressure_rate_kpa_s",),
                 SENSOR_TOUCH: ("touch_n",),
                 SENSOR_OBJECT_POSE: ("markers", "obj_pos", "obj_quat_wxyz", "obj_linvel", "obj_angvel")}
"""The `HandReading` fields of each sensor group."""
_FIELD_SHAPES = {"q": (N_JOINTS,), "qdot": (N_JOINTS,), "pressure_kpa": (N_CYLINDERS,),
                 "tendon_force_n": (N_CYLINDERS,), "joint_effort": (N_JOINTS,),
                 "pressure_rate_kpa_s": (N_CYLINDERS,), "touch_n": (N_TOUCH,), "markers": (N_MARKERS, 3),
                 "obj_pos": (3,), "obj_quat_wxyz": (4,), "obj_linvel": (3,), "obj_angvel": (3,)}
STAMPS_SYSTEM = "system"
"""Stamps are system time (ns since the epoch), the ROS clock of a realtime graph: hardware."""
STAMPS_SIMULATION = "simulation"
"""Stamps are the driver's own time from an arbitrary origin: simulations."""


@dataclass(frozen=True)
class Capabilities:
    """What a driver offers, as the sim node reports it (parameters ``driver_info.*``, topic hand_info).

    Attributes:
        driver: the driver's name.
        can_reset: `HandDriver.reset` restores an initial state by itself.
        can_step: `HandDriver.step` advances time on request (lockstep).
        measures: the optional sensor groups measured (a subset of `SENSOR_GROUPS`).
        stamps: `STAMPS_SYSTEM` or `STAMPS_SIMULATION`.
    """

    driver: str
    can_reset: bool
    can_step: bool
    measures: frozenset[str]
    stamps: str

    def __post_init__(self) -> None:
        unknown = sorted(set(self.measures) - set(SENSOR_GROUPS))
        if unknown:
            raise ConfigurationError(f"driver {self.driver!r}: unknown sensor groups {unknown} in measures; "
                                     f"expected some of {list(SENSOR_GROUPS)}")
        if self.stamps not in (STAMPS_SYSTEM, STAMPS_SIMULATION):
            raise ConfigurationError(f"driver {self.driver!r}: stamps must be {STAMPS_SYSTEM!r} or "
                                     f"{STAMPS_SIMULATION!r}, got {self.stamps!r}")

    def to_json(self) -> str:
        """The hand_info message's text."""
        return json.dumps({"driver": self.driver, "can_reset": self.can_reset, "can_step": self.can_step,
                           "measures": sorted(self.measures), "stamps": self.stamps})

    @classmethod
    def from_json(cls, text: str) -> Capabilities:
        """Parse hand_info's text; ValueError names what is wrong."""
        try:
            d = json.loads(text)
            return cls(driver=str(d["driver"]), can_reset=bool(d["can_reset"]), can_step=bool(d["can_step"]),
                       measures=frozenset(d["measures"]), stamps=str(d["stamps"]))
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"hand_info: not a driver description: {exc}") from exc


def check_reading(reading: HandReading, capabilities: Capabilities, has_object: bool) -> None:
    """Raise `ReadingError` naming the field if `reading` breaks the contract.

    Every field the driver measures (always q, qdot, pressure_kpa, tendon_force_n; the
    declared groups; the object fields only in scenes with an object) must be present,
    of its shape and finite. Fields of groups not declared are ignored (never published).
    """
    if not isinstance(reading, HandReading):
        raise ReadingError(f"read() returned {type(reading).__name__}, not a HandReading")
    if not isinstance(reading.stamp_ns, (int, np.integer)):
        raise ReadingError(f"stamp_ns: expected an integer (ns), got {reading.stamp_ns!r}")
    wanted = ["q", "qdot", "pressure_kpa", "tendon_force_n"]
    for group in SENSOR_GROUPS:
        if group in capabilities.measures and (group != SENSOR_OBJECT_POSE or has_object):
            wanted += GROUP_FIELDS[group]
    for name in wanted:
        value = getattr(reading, name)
        if value is None:
            raise ReadingError(f"{name}: missing (the driver declares it measured)")
        arr = np.asarray(value)
        if arr.shape != _FIELD_SHAPES[name]:
            raise ReadingError(f"{name}: expected shape {_FIELD_SHAPES[name]}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ReadingError(f"{name}: non-finite value")


@dataclass(frozen=True)
class DriverConfig:
    """Everything a driver is configured with.

    Attributes:
        scene: the scene (simulated drivers build it; hardware checks it matches).
        pneumatics: supply, time constant and force ratings.
        noise: sensor noise of simulated drivers.
        locked_joints: joints (`JOINT_NAMES`) fixed at their initial angle, as a mechanical lock
            would: a driver serves them only if it `supports_locked_joints`.
    """

    scene: SceneConfig = field(default_factory=lambda: scene_config("positioning"))
    pneumatics: PneumaticsConfig = field(default_factory=PneumaticsConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    locked_joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class HandReading:
    """One frame of every sensor, exactly what the sim node publishes.

    A field of a sensor group the driver does not measure (`SENSOR_GROUPS`) is None.

    Attributes:
        stamp_ns: the driver's time of measurement, ns (`Capabilities.stamps`: system time
            for hardware, simulation time for simulated drivers). It must advance from one
            reading to the next; a reading whose stamp does not is stale.
        q, qdot: (24,) rad, rad/s, `JOINT_NAMES` order.
        pressure_kpa, tendon_force_n: (40,) kPa gauge, N (p*A without load cells),
            `CYLINDER_NAMES` order.
        joint_effort: (24,) N*m net tendon torque (group ``joint_effort``).
        pressure_rate_kpa_s: (40,) kPa/s (group ``pressure_rate``).
        touch_n: (21,) normal force per touch site, N, `TOUCH_SITE_NAMES` order (group ``touch``).
        markers: (2, 3) marker positions, m, world, `MARKER_NAMES` order (group ``object_pose``;
            None without a tube).
        obj_pos, obj_quat_wxyz, obj_linvel, obj_angvel: the tube's pose and twist as
            estimated from the markers (m, w-x-y-z, m/s, rad/s); None without a tube.
    """

    stamp_ns: int
    q: np.ndarray
    qdot: np.ndarray
    pressure_kpa: np.ndarray
    tendon_force_n: np.ndarray
    joint_effort: np.ndarray | None = None
    pressure_rate_kpa_s: np.ndarray | None = None
    touch_n: np.ndarray | None = None
    markers: np.ndarray | None = None
    obj_pos: np.ndarray | None = None
    obj_quat_wxyz: np.ndarray | None = None
    obj_linvel: np.ndarray | None = None
    obj_angvel: np.ndarray | None = None

    @property
    def has_object(self) -> bool:
        return self.markers is not None

    def state(self, layout: StateLayout) -> np.ndarray:
        """The state vector x of `layout` (see adroit_msgs_py.state.assemble_state)."""
        return assemble_state(layout, self.q, self.qdot, self.pressure_kpa, self.obj_pos,
                              self.obj_quat_wxyz, self.obj_linvel, self.obj_angvel)


def all_finite(a: np.ndarray) -> bool:
    """True if every value of the float array `a` is finite (no NaN, no infinity).

    As ``np.isfinite(a).all()``, in a third of its time on the 40 valve commands: a NaN or an
    infinity makes the sum non-finite, and the scaling keeps a sum of finite float64 values
    (at most 1.8e308 each) from overflowing.
    """
    return math.isfinite(float((a * 1e-300).sum()))

class HandDriver(ABC):
    """The interface between the sim node and a hand (simulated or real).

    Subclasses set `name`, `supports_reset`, `supports_step` and implement the hooks.
    `physics_dt_s` is the step of `step(n)` for drivers that support it.
    """

    name: ClassVar[str] = "driver"
    supports_reset: ClassVar[bool] = False
    supports_step: ClassVar[bool] = False
    supports_locked_joints: ClassVar[bool] = False
    """Whether the driver can hold `DriverConfig.locked_joints` fixed (a simulation, or a hand
    with that joint locked)."""
    measures: ClassVar[frozenset[str]] = frozenset()
    """The optional sensor groups (`SENSOR_GROUPS`) this driver measures."""
    stamps: ClassVar[str] = STAMPS_SYSTEM
    """What `HandReading.stamp_ns` counts: `STAMPS_SYSTEM` (hardware) or `STAMPS_SIMULATION`."""
    physics_dt_s: float = 0.0

    def __init__(self) -> None:
        self._state = "unconfigured"
        self.config: DriverConfig | None = None

    # -- life cycle ----------------------------------------------------------
    def configure(self, config: DriverConfig) -> None:
        """Build or connect for `config`; raises ConfigurationError if it cannot be served."""
        if self._state == "active":
            raise LifecycleError(f"{self.name}: deactivate before configuring again")
        if config.locked_joints and not self.supports_locked_joints:
            raise ConfigurationError(f"{self.name}: cannot lock joints {', '.join(config.locked_joints)} "
                                     "(supports_locked_joints is False)")
        self.on_configure(config)
        self.config = config
        self._state = "inactive"

    def activate(self) -> None:
        """Start reading and accepting commands."""
        self._require("inactive", "activate")
        self.on_activate()
        self._state = "active"

    def deactivate(self) -> None:
        """Stop: vent the hand (a safe state) and release it."""
        if self._state == "active":
            self.on_deactivate()
            self._state = "inactive"

    @property
    def active(self) -> bool:
        return self._state == "active"

    @classmethod
    def capabilities(cls) -> Capabilities:
        """What this driver declares it offers (ConfigurationError if the declaration is invalid)."""
        return Capabilities(driver=cls.name, can_reset=bool(cls.supports_reset), can_step=bool(cls.supports_step),
                            measures=frozenset(cls.measures), stamps=cls.stamps)

    # -- cyclic operations ---------------------------------------------------
    def read(self) -> HandReading:
        """The latest frame of every sensor."""
        self._require("active", "read")
        return self.on_read()

    def write(self, u: np.ndarray) -> int:
        """Hold valve commands `u` (40,) in `CYLINDER_NAMES` order; returns how many were clipped.

        Raises:
            ValueError: wrong length or non-finite values (nothing is written).
        """
        self._require("active", "write")
        vec = np.asarray(u, dtype=np.float64).reshape(-1)
        if vec.shape != (N_CYLINDERS,):
            raise ValueError(f"valve commands: expected {N_CYLINDERS} values, got {vec.size}")
        if not all_finite(vec):
            raise ValueError("valve commands: non-finite value")
        clipped = vec.clip(-1.0, 1.0)
        self.on_write(clipped)
        return int(np.count_nonzero(clipped != vec))

    def reset(self, initial: InitialState) -> None:
        """Restore `initial` (valves closed). Simulation only.

        Time keeps running: a reset takes one control period of driver time, so
        every frame's stamp is unique.
        """
        self._require("active", "reset")
        if not self.supports_reset:
            raise UnsupportedOperation(f"driver {self.name!r} cannot reset itself (hardware is reset by hand)")
        self.on_reset(initial)

    def step(self, n: int) -> None:
        """Advance `n` physics steps of `physics_dt_s`. Simulation only.

        Raises:
            SimulationUnstable: the physics diverged; call `reset` before anything else.
        """
        self._require("active", "step")
        if not self.supports_step:
            raise UnsupportedOperation(f"driver {self.name!r} cannot step time (hardware runs in real time)")
        if n < 1:
            raise ValueError(f"step: expected n >= 1, got {n}")
        self.on_step(n)

    def update(self, config: DriverConfig) -> None:
        """Apply changed pneumatics or noise settings at run time (same scene)."""
        if self.config is not None and config.scene != self.config.scene:
            raise ConfigurationError(f"{self.name}: the scene cannot change at run time")
        self.on_update(config)
        self.config = config

    # -- hooks ---------------------------------------------------------------
    @abstractmethod
    def on_configure(self, config: DriverConfig) -> None: ...

    @abstractmethod
    def on_activate(self) -> None: ...

    @abstractmethod
    def on_deactivate(self) -> None: ...

    @abstractmethod
    def on_read(self) -> HandReading: ...

    @abstractmethod
    def on_write(self, u: np.ndarray) -> None: ...

    def on_reset(self, initial: InitialState) -> None:
        raise UnsupportedOperation(f"driver {self.name!r} does not implement reset")

    def on_step(self, n: int) -> None:
        raise UnsupportedOperation(f"driver {self.name!r} does not implement step")

    def on_update(self, config: DriverConfig) -> None:
        raise UnsupportedOperation(f"driver {self.name!r} cannot change its settings at run time")

    def _require(self, state: str, operation: str) -> None:
        if self._state != state:
            raise LifecycleError(f"{self.name}: {operation} needs state {state!r}, driver is {self._state!r}")


def resolve_driver(name: str) -> type[HandDriver]:
    """The driver class called `name`: builtin, ``package.module:Class`` or entry point.

    Raises:
        ValueError: unknown name, listing the builtin and installed drivers.
    """
    target = BUILTIN_DRIVERS.get(name, name)
    if ":" in target:
        cls = _import_class(target)
    else:
        entry = {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
        if name not in entry:
            known = sorted(BUILTIN_DRIVERS) + sorted(entry)
            raise ValueError(f"driver: unknown driver {name!r}; expected one of {known} "
                             f"or an import path 'package.module:Class'")
        cls = entry[name].load()
    if not (isinstance(cls, type) and issubclass(cls, HandDriver)):
        raise ValueError(f"driver: {name!r} is {cls!r}, not a HandDriver subclass")
    return cls


def _import_class(path: str) -> type:
    module_name, _, attr = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"driver: cannot import {module_name!r}: {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ValueError(f"driver: module {module_name!r} has no {attr!r}") from None


def create_driver(name: str) -> HandDriver:
    """An unconfigured instance of the driver called `name` (see `resolve_driver`)."""
    return resolve_driver(name)()


def measure(stamp_ns: int, truth: dict[str, np.ndarray], force_per_kpa: np.ndarray,
            noise: NoiseConfig, rng: np.random.Generator) -> HandReading:
    """A `HandReading` of simulated true values with sensor noise (for simulated drivers).

    Args:
        truth: ``q``, ``qdot``, ``joint_effort`` (24,), ``pressure_kpa``,
            ``pressure_rate_kpa_s`` (40,), ``touch_n`` (21,) if measured and, with a tube,
            ``markers`` and ``marker_vel`` (2, 3).
        force_per_kpa: (40,) tendon force per kPa (piston area * 1000), N/kPa.
        rng: the noise generator; draws happen in a fixed order (determinism).
    """
    pressure = noisy(truth["pressure_kpa"], noise.pressure_kpa, rng)
    reading = dict(
        stamp_ns=stamp_ns,
        q=noisy(truth["q"], noise.joint_position_rad, rng),
        qdot=noisy(truth["qdot"], noise.joint_velocity_rad_s, rng),
        joint_effort=truth["joint_effort"].copy(),
        pressure_kpa=pressure,
        pressure_rate_kpa_s=truth["pressure_rate_kpa_s"].copy(),
        tendon_force_n=pressure * force_per_kpa,
    )
    if "touch_n" in truth:
        reading["touch_n"] = np.maximum(noisy(truth["touch_n"], noise.touch_n, rng), 0.0)
    if "markers" in truth:
        markers = noisy(truth["markers"], noise.marker_position_m, rng)
        est = estimate_object(markers, noisy(truth["marker_vel"], noise.marker_velocity_m_s, rng))
        reading.update(markers=markers, obj_pos=est.pos, obj_quat_wxyz=est.quat_wxyz,
                       obj_linvel=est.linvel, obj_angvel=est.angvel)
    return HandReading(**reading)
