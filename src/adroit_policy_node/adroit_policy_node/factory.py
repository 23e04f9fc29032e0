"""The factory that validates a policy payload and wraps it as the `Controller` of its kind."""

from __future__ import annotations

from adroit_msgs_py.layout import ACTION_DIM, StateLayout
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet, NeuralNetworkPolicy, Policy
from adroit_policy_node.controller import Controller, PolicyRefused
from adroit_policy_node.lg_policy import LinearGaussianRunner
from adroit_policy_node.nearest import NearestNeighborController


def build_controller(policy: Policy, layout: StateLayout, du: int = ACTION_DIM) -> Controller:
    """Validate `policy` against `layout` and the action size and wrap it for execution.

    Raises:
        PolicyRefused: naming the mismatch (state or action dimension, NN input
            size for its selector, nearest-neighbor key segments).
    """
    if isinstance(policy, LinearGaussianPolicy):
        controller = LinearGaussianRunner(policy, layout)
    elif isinstance(policy, NeuralNetworkPolicy):
        # Imported here: nn_policy pulls in torch, which only NN policies need.
        from adroit_policy_node.nn_policy import NeuralNetworkController
        controller = NeuralNetworkController(policy, layout)
    elif isinstance(policy, NearestNeighborPolicySet):
        controller = NearestNeighborController(policy, layout)
    else:
        raise PolicyRefused(f"policy: unsupported type {type(policy).__name__}")
    if controller.du != du:
        raise PolicyRefused(f"{controller.kind}: expected {du} actions, got {controller.du}")
    return controller
