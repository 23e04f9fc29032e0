"""The sim node's ROS parameters: declaration with descriptors and ranges, validation, configs.

Read-only (fixed at start): ``driver``, ``scene``, ``gravity``, ``timing``,
``publish_rate``. The others may change at run time: pneumatics and noise apply
at once, ``initial_state.*`` at the next reset. An invalid value is refused
with a reason, at start (the node exits with the reason) or at run time
(SetParametersResult.reason).
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from adroit_msgs_py import names
from adroit_sim_node import scenes
from adroit_sim_node.driver import DriverConfig, resolve_driver
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.pneumatics import PneumaticsConfig

_D, _I, _S = ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_STRING
# noise group -> (largest accepted std, unit)
_NOISE_RANGE = {"joint_position_rad": (0.1, "rad"), "joint_velocity_rad_s": (1.0, "rad/s"),
                "pressure_kpa": (50.0, "kPa"), "touch_n": (1.0, "N"),
                "marker_position_m": (0.01, "m"), "marker_velocity_m_s": (0.1, "m/s")}


def _float(lo: float, hi: float) -> dict:
    return dict(type=_D, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


def _parameter_table() -> list[tuple[str, Any, str, dict, bool]]:
    """(name, default, description with units, descriptor fields, read_only) of every parameter."""
    p = PneumaticsConfig()
    noise = NoiseConfig()
    table = [
        (names.PARAM_DRIVER, "mujoco", "hand driver: mujoco, mock, package.module:Class or an "
         "entry point of group adroit_sim_node.drivers", dict(type=_S), True),
        (names.PARAM_SCENE, scenes.POSITIONING, "scene: " + " | ".join(scenes.SCENES), dict(type=_S), True),
        (names.PARAM_GRAVITY, scenes.GRAVITY_AGAINST, "positioning orientation: finger flexion "
         "'against' gravity (palm up) or 'assisted' by it (palm down)", dict(type=_S), True),
        (names.PARAM_TIMING, names.TIMING_REALTIME, "realtime (wall-clock paced) | lockstep "
         "(one control period per valve command)", dict(type=_S), True),
        (names.PARAM_PUBLISH_RATE, 100.0, "realtime sensor publish rate, Hz", _float(1.0, 1000.0), True),
        (names.PARAM_SUPPLY_PRESSURE, p.supply_pressure_kpa, "supply pressure P_s, kPa gauge",
         _float(50.0, 1000.0), False),
        (names.PARAM_TIME_CONSTANT, p.time_constant_s, "cylinder time constant tau, s",
         _float(0.002, 1.0), False),
        (names.PARAM_FINGER_FORCE, p.finger_force_n, "finger tendon force at supply pressure, N",
         _float(1.0, 200.0), False),
        (names.PARAM_WRIST_FORCE, p.wrist_force_n, "wrist tendon force at supply pressure, N",
         _float(1.0, 500.0), False),
        (names.PARAM_COMMAND_TIMEOUT, 0.5, "realtime watchdog: vent all valves after this long "
         "without a valid command, s", _float(0.01, 10.0), False),
        (names.PARAM_RESET_MATCH_TIMEOUT, 5.0, "lockstep: longest a reset waits for every discovered "
         "subscriber of the sensor topics (and one of joint_states) to be matched before it publishes "
         "frame 0, s", _float(0.0, 60.0), False),
        (names.PARAM_INITIAL_POSE, "", "initial hand pose: " + " | ".join(scenes.HAND_POSES)
         + " ('' = the scene's default)", dict(type=_S), False),
        (names.PARAM_INITIAL_YAW, 0.0, "initial tube yaw about world z, rad", _float(-math.pi, math.pi), False),
        (names.PARAM_INITIAL_NOISE, 0.0, "initial-state noise, fraction of each variable's range",
         _float(0.0, 0.5), False),
        (names.PARAM_INITIAL_SEED, 0, "seed of initial-state and sensor noise",
         dict(type=_I, integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)]), False),
    ]
    for group in names.PARAM_NOISE_GROUPS:
        top, unit = _NOISE_RANGE[group]
        table.append((names.PARAM_NOISE_PREFIX + group, getattr(noise, group),
                      f"sensor noise std, {unit}", _float(0.0, top), False))
    return table


class SimParameters:
    """Declares the node's parameters and turns their values into driver configs."""

    def __init__(self, node: Node):
        self._node = node
        self._read_only = set()
        self.initial_changed = False
        node.add_on_set_parameters_callback(self._validate)
        for name, default, description, desc, read_only in _parameter_table():
            if read_only:
                self._read_only.add(name)
            node.declare_parameter(name, default, ParameterDescriptor(
                name=name, description=description, read_only=read_only, **desc))

    def value(self, name: str) -> Any:
        return self._node.get_parameter(name).value

    def _values(self, overrides: list[Parameter] = ()) -> dict[str, Any]:
        values = {n: self._node.get_parameter(n).value for n, *_ in _parameter_table()
                  if self._node.has_parameter(n)}
        values.update({p.name: p.value for p in overrides})
        return values

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse any value the configs reject, with the reason."""
        values = self._values(params)
        try:
            if len(values) == len(_parameter_table()):
                build_config(values)
                initial_state(values, draw=0)
            for p in params:
                check_one(p.name, p.value)
        except (ValueError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if any(p.name.startswith("initial_state.") for p in params):
            self.initial_changed = True
        return SetParametersResult(successful=True)

    def config(self) -> DriverConfig:
        return build_config(self._values())

    def initial(self, draw: int) -> scenes.InitialState:
        return initial_state(self._values(), draw)


def default_values() -> dict[str, Any]:
    """Every parameter's default value, by name (what a node started without overrides holds)."""
    return {name: default for name, default, *_ in _parameter_table()}


def check_one(name: str, value: Any) -> None:
    """Raise ValueError with the reason if the single value is invalid."""
    if name == names.PARAM_TIMING and value not in names.TIMINGS:
        raise ValueError(f"{name}: expected one of {names.TIMINGS}, got {value!r}")
    if name == names.PARAM_DRIVER:
        resolve_driver(value)
    if name == names.PARAM_SCENE and value not in scenes.SCENES:
        raise ValueError(f"{name}: expected one of {scenes.SCENES}, got {value!r}")
    if name == names.PARAM_GRAVITY and value not in scenes.GRAVITIES:
        raise ValueError(f"{name}: expected one of {scenes.GRAVITIES}, got {value!r}")


def build_config(values: dict[str, Any]) -> DriverConfig:
    """The DriverConfig of a full set of parameter values (raises ValueError)."""
    return DriverConfig(
        scene=scenes.scene_config(values[names.PARAM_SCENE], values[names.PARAM_GRAVITY]),
        pneumatics=PneumaticsConfig(
            supply_pressure_kpa=values[names.PARAM_SUPPLY_PRESSURE],
            time_constant_s=values[names.PARAM_TIME_CONSTANT],
            finger_force_n=values[names.PARAM_FINGER_FORCE],
            wrist_force_n=values[names.PARAM_WRIST_FORCE]),
        noise=NoiseConfig(**{g: values[names.PARAM_NOISE_PREFIX + g] for g in names.PARAM_NOISE_GROUPS}),
    )


def initial_state(values: dict[str, Any], draw: int) -> scenes.InitialState:
    """The InitialState of a full set of parameter values (raises ValueError)."""
    return scenes.InitialState(
        hand_pose=values[names.PARAM_INITIAL_POSE],
        object_yaw_rad=values[names.PARAM_INITIAL_YAW],
        noise_fraction=values[names.PARAM_INITIAL_NOISE],
        seed=values[names.PARAM_INITIAL_SEED],
        draw=draw,
    )
