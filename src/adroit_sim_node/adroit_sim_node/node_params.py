"""The sim node's ROS parameters: declared with descriptors and ranges, mapped onto `SimSettings`.

Every parameter is a field of `adroit_sim_node.settings.SimSettings` (the table
`settings.PARAMETERS` gives its name, range, meaning and whether it is read-only; its default is
the field's). Read-only (fixed at start): ``driver``, ``scene``, ``gravity``, ``timing``,
``publish_rate``. The others may change at run time: pneumatics and noise apply at once,
``initial_state.*`` at the next reset. An invalid value is refused with a reason, at start (the
node exits with the reason) or at run time (SetParametersResult.reason): whatever `SimSettings`
refuses, and a driver name that does not resolve.
"""

from __future__ import annotations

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
from adroit_sim_node.driver import resolve_driver
from adroit_sim_node.settings import PARAMETERS, ParameterSpec, SimSettings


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
    """Declares the node's parameters and turns their values into `SimSettings`."""

    def __init__(self, node: Node):
        self._node = node
        self.initial_changed = False
        node.add_on_set_parameters_callback(self._validate)
        defaults = SimSettings()
        for spec in PARAMETERS:
            default = defaults.value(spec.name)
            node.declare_parameter(spec.name, default, descriptor(spec, default))

    def value(self, name: str) -> Any:
        return self._node.get_parameter(name).value

    def _values(self, overrides: list[Parameter] = ()) -> dict[str, Any]:
        values = {p.name: self._node.get_parameter(p.name).value for p in PARAMETERS
                  if self._node.has_parameter(p.name)}
        values.update({p.name: p.value for p in overrides})
        return values

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse any value the settings reject, with the reason."""
        values = self._values(params)
        try:
            if len(values) == len(PARAMETERS):
                SimSettings.from_parameters(values)
            for p in params:
                check_one(p.name, p.value)
        except (ValueError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if any(p.name.startswith("initial_state.") for p in params):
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
