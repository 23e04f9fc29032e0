"""The sim's settings: one typed value that holds every sim parameter, in process and on the graph.

`SimSettings` is what a sim is started with: the driver, the scene and its orientation, the
timing, the pneumatics, the sensor noise, the watchdogs and the initial state that each reset
restores. In process it is passed as it is: `open_driver(settings)` gives the active driver and
``driver.reset(settings.initial_state(draw))`` restores its initial state. The sim node maps its
ROS parameters onto it (`SimSettings.from_parameters`, used by `node_params`), and a launcher
maps it back onto them (`SimSettings.ros_parameters`); both go through the one table
`PARAMETERS` (ROS name, field, accepted range, meaning), so in process and on the graph a value
is accepted or refused alike (a refused value raises ValueError naming the field).

No ROS here: the table's names are strings of `adroit_msgs_py.names`.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace

from adroit_msgs_py import names
from adroit_msgs_py.layout import JOINT_NAMES
from adroit_sim_node import scenes
from adroit_sim_node.driver import DriverConfig, HandDriver, resolve_driver
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.pneumatics import PNEUMATICS_MODELS, PneumaticsConfig

NOISE_FIELD_PREFIX = "noise."
"""Prefix of the `PARAMETERS` fields that are fields of `SimSettings.noise` (a `NoiseConfig`)."""
SEED_MAX = 2**31 - 1
"""Largest initial-state seed (the ROS parameter is a 32-bit integer)."""


@dataclass(frozen=True)
class ParameterSpec:
    """One sim parameter.

    Attributes:
        name: the ROS parameter name (`adroit_msgs_py.names`).
        field: the `SimSettings` field it sets (``noise.<group>``: a field of its `NoiseConfig`).
        description: what it means, with its unit (the ROS descriptor's description).
        bounds: the accepted closed range of a number, or None.
        read_only: fixed once a sim node has started.
    """

    name: str
    field: str
    description: str
    bounds: tuple[float, float] | None = None
    read_only: bool = False


_NOISE_BOUNDS = {"joint_position_rad": (0.1, "rad"), "joint_velocity_rad_s": (1.0, "rad/s"),
                 "pressure_kpa": (50.0, "kPa"), "touch_n": (1.0, "N"),
                 "marker_position_m": (0.01, "m"), "marker_velocity_m_s": (0.1, "m/s")}
"""Noise group -> (largest accepted std, unit)."""

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(names.PARAM_DRIVER, "driver", "hand driver: mujoco, mock, package.module:Class or an "
                  "entry point of group adroit_sim_node.drivers", read_only=True),
    ParameterSpec(names.PARAM_SCENE, "scene", "scene: " + " | ".join(scenes.SCENES), read_only=True),
    ParameterSpec(names.PARAM_OBJECT, "object", "the object of the rotation or pickup scene: "
                  + " | ".join(scenes.OBJECTS), read_only=True),
    ParameterSpec(names.PARAM_GRAVITY, "gravity", "positioning orientation: finger flexion 'against' "
                  "gravity (palm up) or 'assisted' by it (palm down)", read_only=True),
    ParameterSpec(names.PARAM_TIMING, "timing", "realtime (wall-clock paced) | lockstep (one control "
                  "period per valve command)", read_only=True),
    ParameterSpec(names.PARAM_PUBLISH_RATE, "publish_rate_hz", "realtime sensor publish rate, Hz",
                  (1.0, 1000.0), read_only=True),
    ParameterSpec(names.PARAM_SUPPLY_PRESSURE, "supply_pressure_kpa", "supply pressure P_s, kPa gauge",
                  (50.0, 1000.0)),
    ParameterSpec(names.PARAM_TIME_CONSTANT, "time_constant_s", "cylinder time constant tau, s", (0.002, 1.0)),
    ParameterSpec(names.PARAM_PNEUMATICS_MODEL, "pneumatics_model", "law of the cylinder pressures: "
                  "first_order (valves only) | chamber (valves and piston stroke: an air spring)",
                  read_only=True),
    ParameterSpec(names.PARAM_LOCKED_JOINTS, "locked_joints", "joints fixed in the model at their initial "
                  "angle, comma-separated ('' = none; WRJ0,WRJ1 locks the wrist)", read_only=True),
    ParameterSpec(names.PARAM_FINGER_FORCE, "finger_force_n", "finger tendon force at supply pressure, N",
                  (1.0, 200.0)),
    ParameterSpec(names.PARAM_WRIST_FORCE, "wrist_force_n", "wrist tendon force at supply pressure, N",
                  (1.0, 500.0)),
    ParameterSpec(names.PARAM_COMMAND_TIMEOUT, "command_timeout_s", "realtime watchdog: vent all valves "
                  "after this long without a valid command, s", (0.01, 10.0)),
    ParameterSpec(names.PARAM_RESET_MATCH_TIMEOUT, "reset_match_timeout_s", "lockstep: longest a reset "
                  "waits for every discovered subscriber of the sensor topics (and one of joint_states) "
                  "to be matched before it publishes frame 0, s", (0.0, 60.0)),
    ParameterSpec(names.PARAM_DRIVER_TIMEOUT, "driver_timeout_s", "deadline of a driver read or write, s; "
                  "a call past it is a driver failure", (0.001, 10.0)),
    ParameterSpec(names.PARAM_DRIVER_RESET_TIMEOUT, "driver_reset_timeout_s", "deadline of a driver reset "
                  "(and of its configuration at start-up), s", (0.01, 600.0)),
    ParameterSpec(names.PARAM_DRIVER_FAULT_LIMIT, "driver_fault_limit", "driver failures in a row (late, "
                  "raising, bad or stale readings) that make a fault: vent, report, publish nothing", (1, 1000)),
    ParameterSpec(names.PARAM_HOMING_TIMEOUT, "homing_timeout_s", "a driver that cannot reset: longest "
                  "a reset servoes the joints towards the initial posture, s", (0.5, 600.0)),
    ParameterSpec(names.PARAM_INITIAL_POSE, "hand_pose", "initial hand pose: " + " | ".join(scenes.HAND_POSES)
                  + " ('' = the scene's default)"),
    ParameterSpec(names.PARAM_INITIAL_HEADING, "heading_rad", "initial tube heading (yaw about world z), rad",
                  (-math.pi, math.pi)),
    ParameterSpec(names.PARAM_INITIAL_NOISE, "noise_fraction", "initial-state noise, fraction of each "
                  "variable's range", (0.0, 0.5)),
    ParameterSpec(names.PARAM_INITIAL_SEED, "seed", "seed of initial-state and sensor noise", (0, SEED_MAX)),
) + tuple(
    ParameterSpec(names.PARAM_NOISE_PREFIX + group, NOISE_FIELD_PREFIX + group, f"sensor noise std, {unit}",
                  (0.0, top))
    for group, (top, unit) in ((g, _NOISE_BOUNDS[g]) for g in names.PARAM_NOISE_GROUPS)
)
"""Every sim parameter, in declaration order."""

BY_NAME: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}
"""`PARAMETERS` by ROS name."""
BY_FIELD: dict[str, ParameterSpec] = {p.field: p for p in PARAMETERS}
"""`PARAMETERS` by field."""

_PNEUMATICS = PneumaticsConfig()


@dataclass(frozen=True)
class SimSettings:
    """Every setting of a simulated (or real) hand; the fields are the sim node's parameters.

    Attributes:
        driver: ``mujoco``, ``mock``, ``package.module:Class`` or an entry point name
            (`adroit_sim_node.driver.resolve_driver`; resolved by `open_driver`).
        scene: one of `scenes.SCENES`.
        object: the scene's object, one of `scenes.OBJECTS` (the positioning scene has none:
            only the default is accepted there).
        gravity: `scenes.GRAVITIES` (only the positioning scene offers "assisted").
        timing: `names.TIMINGS` (a sim node's; in process every step is on request).
        publish_rate_hz: realtime sensor publish rate, Hz.
        supply_pressure_kpa, time_constant_s, finger_force_n, wrist_force_n: the pneumatics
            (`PneumaticsConfig`).
        pneumatics_model: the law of the pressures, one of `pneumatics.PNEUMATICS_MODELS`
            (`PneumaticsConfig.model`).
        locked_joints: comma-separated `JOINT_NAMES` held at their initial angle by the model
            itself, as a mechanical lock ("" = none; `DriverConfig.locked_joints`).
        command_timeout_s: realtime watchdog, s.
        reset_match_timeout_s: lockstep reset's wait for matched subscribers, s.
        driver_timeout_s, driver_reset_timeout_s: deadlines of driver calls, s.
        driver_fault_limit: failures in a row that make a driver fault.
        homing_timeout_s: longest homing of a driver that cannot reset, s.
        hand_pose: the initial pose, a name in `scenes.HAND_POSES`, or "" for the scene's default.
        heading_rad: the tube's initial heading (yaw about world z), rad, in [-pi, pi].
        noise_fraction: initial-state noise, fraction of each variable's range, in [0, 0.5].
        seed: seed of the initial-state and sensor noise, in [0, `SEED_MAX`].
        noise: the sensor noise (`NoiseConfig`; parameters ``noise.<group>``).
    """

    driver: str = "mujoco"
    scene: str = scenes.POSITIONING
    object: str = scenes.DEFAULT_OBJECT
    gravity: str = scenes.GRAVITY_AGAINST
    timing: str = names.TIMING_REALTIME
    publish_rate_hz: float = 100.0
    supply_pressure_kpa: float = _PNEUMATICS.supply_pressure_kpa
    time_constant_s: float = _PNEUMATICS.time_constant_s
    pneumatics_model: str = _PNEUMATICS.model
    locked_joints: str = ""
    finger_force_n: float = _PNEUMATICS.finger_force_n
    wrist_force_n: float = _PNEUMATICS.wrist_force_n
    command_timeout_s: float = 0.5
    reset_match_timeout_s: float = 5.0
    driver_timeout_s: float = 0.1
    driver_reset_timeout_s: float = 10.0
    driver_fault_limit: int = 5
    homing_timeout_s: float = 15.0
    hand_pose: str = ""
    heading_rad: float = 0.0
    noise_fraction: float = 0.0
    seed: int = 0
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "noise":
                object.__setattr__(self, f.name, _checked(f.name, f.type, getattr(self, f.name)))
        if not isinstance(self.noise, NoiseConfig):
            raise ValueError(f"noise: expected a NoiseConfig, got {self.noise!r}")
        for f in fields(NoiseConfig):
            _check_bounds(NOISE_FIELD_PREFIX + f.name, getattr(self.noise, f.name))
        if not self.driver:
            raise ValueError("driver: expected a driver name, got ''")
        if self.timing not in names.TIMINGS:
            raise ValueError(f"timing: expected one of {names.TIMINGS}, got {self.timing!r}")
        if self.pneumatics_model not in PNEUMATICS_MODELS:
            raise ValueError(f"pneumatics_model: expected one of {PNEUMATICS_MODELS}, "
                             f"got {self.pneumatics_model!r}")
        unknown = [j for j in self.locked_joint_names if j not in JOINT_NAMES]
        if unknown or len(set(self.locked_joint_names)) != len(self.locked_joint_names):
            raise ValueError(f"locked_joints: expected distinct joint names separated by commas, got "
                             f"{self.locked_joints!r}" + (f" ({unknown[0]!r} is not a joint)" if unknown else ""))
        scenes.scene_config(self.scene, self.gravity, self.object)  # scene, gravity, object, together
        if self.hand_pose and self.hand_pose not in scenes.HAND_POSES:
            raise ValueError(f"hand_pose: unknown pose {self.hand_pose!r}; expected one of "
                             f"{sorted(scenes.HAND_POSES)}")

    # -- what a driver is given ------------------------------------------------
    @property
    def locked_joint_names(self) -> tuple[str, ...]:
        """`locked_joints` as a tuple of joint names."""
        return tuple(j.strip() for j in self.locked_joints.split(",") if j.strip())

    def driver_config(self) -> DriverConfig:
        """The driver's configuration: scene, pneumatics and sensor noise."""
        return DriverConfig(
            scene=scenes.scene_config(self.scene, self.gravity, self.object),
            pneumatics=PneumaticsConfig(
                supply_pressure_kpa=self.supply_pressure_kpa, time_constant_s=self.time_constant_s,
                finger_force_n=self.finger_force_n, wrist_force_n=self.wrist_force_n,
                model=self.pneumatics_model),
            noise=self.noise,
            locked_joints=self.locked_joint_names,
        )

    def initial_state(self, draw: int) -> scenes.InitialState:
        """The state reset number `draw` (since these settings were made) restores."""
        return scenes.InitialState(hand_pose=self.hand_pose, heading_rad=self.heading_rad,
                                   noise_fraction=self.noise_fraction, seed=self.seed, draw=draw)

    # -- ROS parameters --------------------------------------------------------
    @classmethod
    def from_parameters(cls, values: Mapping[str, object]) -> SimSettings:
        """The settings of ROS parameter values by name (`PARAMETERS`); the others keep their defaults.

        Raises:
            ValueError: an unknown name, or a value that is refused (naming its field).
        """
        unknown = sorted(set(values) - set(BY_NAME))
        if unknown:
            raise ValueError(f"unknown sim parameters {unknown}; expected some of {sorted(BY_NAME)}")
        top: dict[str, object] = {}
        noise: dict[str, object] = {}
        for name, value in values.items():
            key = BY_NAME[name].field
            if key.startswith(NOISE_FIELD_PREFIX):
                noise[key[len(NOISE_FIELD_PREFIX):]] = _checked(key, "float", value)
            else:
                top[key] = value
        if noise:
            top["noise"] = replace(NoiseConfig(), **noise)
        return cls(**top)

    def value(self, name: str) -> object:
        """The value of the ROS parameter `name`."""
        key = BY_NAME[name].field
        if key.startswith(NOISE_FIELD_PREFIX):
            return getattr(self.noise, key[len(NOISE_FIELD_PREFIX):])
        return getattr(self, key)

    def ros_parameters(self, changed_only: bool = False) -> dict[str, object]:
        """The ROS parameter values of these settings by name, in `PARAMETERS` order (every one,
        or only those that differ from the defaults), e.g. to start a sim node with them."""
        values = {p.name: self.value(p.name) for p in PARAMETERS}
        if changed_only:
            default = _default()
            values = {n: v for n, v in values.items() if v != default.value(n)}
        return values


@functools.lru_cache(maxsize=1)
def _default() -> SimSettings:
    return SimSettings()


def _checked(name: str, kind: str, value: object) -> object:
    """`value` of the field `name` of type `kind` ("str", "float", "int"), checked (floats as float)."""
    if kind == "str":
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    if kind == "int":
        if not isinstance(value, numbers.Integral):
            raise ValueError(f"{name}: expected an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
    _check_bounds(name, value)
    return value


def _check_bounds(name: str, value: float) -> None:
    bounds = BY_FIELD[name].bounds
    if bounds is not None and not (math.isfinite(value) and bounds[0] <= value <= bounds[1]):
        raise ValueError(f"{name}: expected a value in [{bounds[0]}, {bounds[1]}], got {value}")


def open_driver(settings: SimSettings) -> HandDriver:
    """The settings' driver, resolved, configured and activated, as a sim node starts it.

    Its initial state is restored with ``driver.reset(settings.initial_state(draw))``.

    Raises:
        ValueError: an unknown driver (`resolve_driver`).
        ConfigurationError: the driver cannot serve the settings.
    """
    driver = resolve_driver(settings.driver)()
    driver.configure(settings.driver_config())
    driver.activate()
    return driver
