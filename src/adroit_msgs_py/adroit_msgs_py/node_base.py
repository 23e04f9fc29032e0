"""The base of every ADROIT node: parameters as a ROS user types them, timers no parameter can stop.

* A double parameter takes an integer too (``-p supply_pressure_kpa:=500`` at start-up,
  ``ros2 param set ... 500`` at run time): the integer is taken as the float it names. rclpy
  would refuse it ("expecting type 'DOUBLE'"), and 500 for 500.0 is what ROS users type.
* A value rclpy refuses at declaration (the wrong type, out of range, refused by a check) raises
  `node_main.ParameterRefused` naming the parameter and the reason in one line, which
  `node_main.run_node` prints before exiting with status 2.
* `create_steady_timer`: a timer on the steady clock. A node's own clock is ROS time, which
  ``use_sim_time`` switches to /clock at run time: a watchdog or a rate on it stops when /clock
  does (or never started). Every timer of our nodes measures wall time, so none is on ROS time.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.timer import Timer

from adroit_msgs_py.node_main import ParameterRefused

_REASON = re.compile(r"Reason: (?P<reason>.*): [^:]*$", re.DOTALL)
"""rclpy's InvalidParameterValueException text: 'Invalid parameter value (V) for parameter.
Reason: R: NAME'; R is what the refusing check said."""


def _declares_double(value: Any, descriptor: ParameterDescriptor | None) -> bool:
    if isinstance(value, float):
        return True
    return (isinstance(value, Parameter.Type) and value == Parameter.Type.DOUBLE) or (
        descriptor is not None and descriptor.type == ParameterType.PARAMETER_DOUBLE and value is None)


def _value_reason(exc: InvalidParameterValueException) -> str:
    match = _REASON.search(str(exc))
    return match.group("reason") if match else str(exc)


class AdroitNode(Node):
    """An rclpy node with the conventions of the module docstring."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.add_pre_set_parameters_callback(self._integers_as_doubles)

    def declare_parameter(self, name: str, value: Any = None, descriptor: ParameterDescriptor | None = None,
                          ignore_override: bool = False) -> Parameter:
        """`Node.declare_parameter`, an integer override of a double taken as a float, and a
        refused value raised as `ParameterRefused`."""
        # The overrides (from --ros-args) are only reachable as rclpy's own attribute.
        override = self._parameter_overrides.get(name)
        if (override is not None and override.type_ == Parameter.Type.INTEGER
                and _declares_double(value, descriptor)):
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        try:
            return super().declare_parameter(name, value, descriptor, ignore_override)
        except InvalidParameterTypeException:
            got = self._parameter_overrides[name]
            expected = Parameter.Type.from_parameter_value(value).name.lower() if value is not None else "other"
            raise ParameterRefused(name, f"expected a {expected} value, got {got.value!r} "
                                         f"({got.type_.name.lower()})") from None
        except InvalidParameterValueException as exc:
            raise ParameterRefused(name, _value_reason(exc)) from None

    def _integers_as_doubles(self, params: list[Parameter]) -> list[Parameter]:
        """Run time: an integer for a declared double parameter is taken as the float it names."""
        out = []
        for p in params:
            if (p.type_ == Parameter.Type.INTEGER and self.has_parameter(p.name)
                    and self.get_parameter(p.name).type_ == Parameter.Type.DOUBLE):
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def create_steady_timer(self, period_s: float, callback: Callable,
                            callback_group: CallbackGroup | None = None) -> Timer:
        """A timer of `period_s` wall seconds on the steady clock, whatever ``use_sim_time`` says."""
        return self.create_timer(period_s, callback, callback_group=callback_group, clock=self.steady_clock)
