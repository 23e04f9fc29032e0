"""The controller interface every policy kind implements, and its errors and checks.

A `Controller` is what the node holds between episodes. At the start of an
episode it is asked for the `EpisodeController` that runs this episode: a
linear-Gaussian or neural-network policy returns itself, a nearest-neighbor
set returns the local policy nearest to the initial state. The episode
controller gives the mean action and the exploration factor of each step.

A controller also says which optional sensors of the hand it reads beyond the
state (`Controller.sensors`, e.g. touch for a network with touch inputs);
`check_sensors` refuses it on a hand whose driver does not measure them (a state
layout with an object always needs the object's pose).

The concrete kinds live in `lg_policy`, `nn_policy` and `nearest`; the factory that
validates a payload and picks the kind is `adroit_policy_node.factory.build_controller`.
This module imports none of them, so each kind depends on it and not the reverse.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np
from adroit_msgs_py.layout import StateLayout
from adroit_sim_node.driver import SENSOR_OBJECT_POSE, Capabilities

KIND_LINEAR_GAUSSIAN = "linear_gaussian"
KIND_NEURAL_NETWORK = "neural_network"
KIND_NEAREST_NEIGHBOR = "nearest_neighbor"

Observations = Mapping[str, np.ndarray]
"""Per-frame readings beside x, by name (e.g. ``"tactile"``: (21,) N)."""


class EpisodeController(Protocol):
    """The policy that runs one episode."""

    du: int

    def mean(self, t: int, x: np.ndarray, obs: Observations) -> np.ndarray:
        """Mean action (du,) at step t for state x (dx,) and observations `obs`."""

    def chol(self, t: int) -> np.ndarray:
        """(du, du) lower-triangular exploration factor of step t."""


class Controller(Protocol):
    """A validated policy of any kind, bound to a state layout."""

    kind: str
    version: int
    du: int
    horizon: int | None
    """Steps the policy is defined for; None if time-invariant."""
    sensors: Mapping[str, str]
    """The optional sensor groups (`adroit_sim_node.driver.SENSOR_GROUPS`) the policy reads beyond
    the state, each with why (e.g. ``{"touch": "selector 'proprio_touch' reads the touch forces"}``)."""

    def start_episode(self, x0: np.ndarray, obs0: Observations) -> tuple[EpisodeController, dict[str, str]]:
        """The controller of an episode starting at x0, and metadata to record with the sample."""


class PolicyRefused(ValueError):
    """A policy that does not fit this controller; the message names the problem."""


def check_horizon(controller: Controller, ticks: int) -> None:
    """Raise PolicyRefused if `controller` is not defined for `ticks` steps."""
    if controller.horizon is not None and controller.horizon < ticks:
        raise PolicyRefused(
            f"{controller.kind} v{controller.version}: horizon {controller.horizon} is shorter "
            f"than episode.ticks {ticks}"
        )


def check_state_dim(kind: str, dx: int, layout: StateLayout) -> None:
    """Raise PolicyRefused unless a policy's state dimension matches `layout`."""
    if dx != layout.dim:
        raise PolicyRefused(f"{kind}: state dimension {dx} does not match layout {layout.name!r} ({layout.dim})")


def check_sensors(controller: Controller, layout: StateLayout, hand: Capabilities) -> None:
    """Raise PolicyRefused, naming the sensor and the driver, unless `hand` measures what
    `controller` reads under `layout` (an object layout needs the object's pose)."""
    needs = dict(controller.sensors)
    if layout.has_object:
        needs.setdefault(SENSOR_OBJECT_POSE, f"state layout {layout.name!r} holds the object's pose")
    missing = [f"sensor {group!r} ({why})" for group, why in sorted(needs.items()) if group not in hand.measures]
    if missing:
        measured = ", ".join(sorted(hand.measures)) or "none of the optional sensors"
        raise PolicyRefused(f"{controller.kind} v{controller.version} needs {' and '.join(missing)}, which "
                            f"driver {hand.driver!r} does not measure (it measures {measured})")
