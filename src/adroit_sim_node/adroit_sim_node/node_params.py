"""The sim node's ROS parameters: declared with descriptors and ranges, mapped onto `SimSettings`.

Every parameter is a field of `adroit_sim_node.settings.SimSettings` (the table
`settings.PARAMETERS` gives its name, range, meaning and whether it is read-only; its default is
the field's). Read-only (fixed at start): ``driver``, ``scene``, ``gravity``, ``timing``,
``publish_rate``, ``pneumatics_model`` (the MuJoCo hand compiles each law's actuators). The
others may change at run time: pneumatics and noise apply at once, ``initial_state.*`` at the
next reset. An invalid value is refused with a reason, at start (the
node exits with the reason) or at run time (SetParametersResult.reason): whatever `SimSettings`
refuses, a driver name that does not resolve, and a change the driver cannot apply (a hardware
hand's supply pressure: the old value stays). The node's read-only ``driver_info.*`` say what
the driver offers.

``use_sim_time`` is refused on a realtime sim, at start and at run time: such a sim is the hand,
paced by the wall clock, and stamps its frames with it; on /clock its stamps would mean nothing
(and no /clock may come at all). A lockstep sim publishes /clock itself and may follow it. The
node's timers are on the steady clock either way (`node_base.AdroitNode.create_steady_timer`),
so no parameter can stop its watchdog.
"""

from __future__ import annotations

from collections.abc import Callable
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
from rclpy.time_source import USE_SIM_TIME_NAME

from adroit_msgs_py import names
from adroit_msgs_py.node_main import ParameterRefused
from adroit_sim_node.driver import DriverError, UnsupportedOperation, resolve_driver
from adroit_sim_node.settings import BY_NAME, PARAMETERS, ParameterSpec, SimSettings


def descriptor(spec: ParameterSpec, default: Any) -> ParameterDescriptor:
    """The ROS descriptor of the parameter `spec` whose default is `default`."""
    fields: dict[str, Any] = dict(name=spec.name, description=spec.description, read_only=spec.read_only)
    if isinstance(default, str):
        fields["type"] = ParameterType.PARAMETER_STRING
    elif isinstance(default, int):
        fields["type"] = ParameterType.PARAMETER_INTEGER
        if spec.bounds is not None:
            lo, hi = spec.bounds
            fields["integer_range"] = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    else:
        fields["type"] = ParameterType.PARAMETER_DOUBLE
        if spec.bounds is not None:
            lo, hi = spec.bounds
            fields["floating_point_range"] = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return ParameterDescriptor(**fields)


class SimParameters:
    """Declares the node's parameters and turns their values into `SimSettings`.

    `apply(settings)` is called with the settings a run-time change would give, before
    the change is accepted; it raises (UnsupportedOperation, ConfigurationError,
    DriverError, ValueError) with the reason when the hand cannot apply them, and the
    change is refused with that reason: the old value stays.
    """

    def __init__(self, node: Node, apply: Callable[[SimSettings], None] | None = None):
        self._node = node
        self.apply = apply
        self.initial_changed = False
        node.add_on_set_parameters_callback(self._validate)
        defaults = SimSettings()
        for spec in PARAMETERS:
            default = defaults.value(spec.name)
            node.declare_parameter(spec.name, default, descriptor(spec, default))
        if self._sim_time_refused(node.get_parameter(USE_SIM_TIME_NAME).value):
            raise ParameterRefused(USE_SIM_TIME_NAME, self._sim_time_refused(True))

    def _sim_time_refused(self, use_sim_time: object) -> str | None:
        """Why ``use_sim_time`` = `use_sim_time` is refused now, or None."""
        if use_sim_time is True and self.value(names.PARAM_TIMING) == names.TIMING_REALTIME:
            return ("a realtime sim keeps the wall clock (it paces the hand, stamps its frames and "
                    "runs its watchdog); use_sim_time is for the nodes of a lockstep graph")
        return None

    def value(self, name: str) -> Any:
        return self._node.get_parameter(name).value

    def _values(self, overrides: list[Parameter] = ()) -> dict[str, Any]:
        values = {p.name: self._node.get_parameter(p.name).value for p in PARAMETERS
                  if self._node.has_parameter(p.name)}
        values.update({p.name: p.value for p in overrides if p.name in BY_NAME})
        return values

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse any value the settings reject, or the hand cannot apply, with the reason."""
        for p in params:
            if (p.name == USE_SIM_TIME_NAME and self._node.has_parameter(names.PARAM_TIMING)
                    and (reason := self._sim_time_refused(p.value)) is not None):
                return SetParametersResult(successful=False, reason=reason)
        ours = [p for p in params if p.name in BY_NAME]  # the node's own driver_info.* are read-only
        values = self._values(ours)
        try:
            for p in ours:
                check_one(p.name, p.value)
            if len(values) == len(PARAMETERS):
                settings = SimSettings.from_parameters(values)
                if self.apply is not None:
                    self.apply(settings)
        except (ValueError, KeyError, DriverError, UnsupportedOperation) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if any(p.name.startswith("initial_state.") for p in ours):
            self.initial_changed = True
        return SetParametersResult(successful=True)

    def settings(self) -> SimSettings:
        """The settings of the parameters' current values."""
        return SimSettings.from_parameters(self._values())


def check_one(name: str, value: Any) -> None:
    """Raise ValueError with the reason if the single value is invalid (the others at their defaults)."""
    SimSettings.from_parameters({name: value})
    if name == names.PARAM_DRIVER:
        resolve_driver(value)
