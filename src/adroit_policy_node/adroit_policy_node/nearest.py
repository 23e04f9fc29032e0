"""The nearest-neighbor policy (paper section 8.3).

At the start of an episode the key of the initial state (by default the
object's orientation, the rotation vector obj_rot in rad) is compared, by
Euclidean distance, with the key each local policy was trained from; the
nearest local linear-Gaussian policy then runs for the whole episode.
"""

from __future__ import annotations

import numpy as np
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet

from adroit_policy_node.controller import (
    KIND_NEAREST_NEIGHBOR,
    EpisodeController,
    Observations,
    PolicyRefused,
    check_state_dim,
)
from adroit_policy_node.lg_policy import LinearGaussianRunner

KIND = KIND_NEAREST_NEIGHBOR


def key_of(layout: StateLayout, segments: tuple[str, ...], x: np.ndarray) -> np.ndarray:
    """The key (sum of segment sizes,) of state x (dx,): its `segments` concatenated."""
    return np.concatenate([x[layout.slice(s)] for s in segments])


def _check_key(policy: NearestNeighborPolicySet, layout: StateLayout) -> None:
    for seg in policy.key_segments:
        try:
            layout.slice(seg)
        except KeyError as err:
            raise PolicyRefused(f"{KIND}: key segment {seg!r} is not in layout {layout.name!r}: {err}") from None
    size = sum(layout.slice(s).stop - layout.slice(s).start for s in policy.key_segments)
    if size != policy.keys.shape[1]:
        raise PolicyRefused(
            f"{KIND}: keys have {policy.keys.shape[1]} values but segments {list(policy.key_segments)} have {size}"
        )


class NearestNeighborController:
    """A `NearestNeighborPolicySet` validated against a layout."""

    kind = KIND

    def __init__(self, policy: NearestNeighborPolicySet, layout: StateLayout):
        check_state_dim(KIND, policy.dx, layout)
        _check_key(policy, layout)
        self.policy = policy
        self.layout = layout
        self.version = policy.version
        self.du = policy.du
        self.horizon: int | None = policy.horizon
        self.sensors: dict[str, str] = {}
        self.local = tuple(LinearGaussianRunner(p, layout) for p in policy.policies)

    def select(self, x0: np.ndarray) -> int:
        """Index of the local policy nearest to the initial state x0 (dx,)."""
        return self.policy.nearest(key_of(self.layout, self.policy.key_segments, x0))

    def start_episode(self, x0: np.ndarray, obs0: Observations) -> tuple[EpisodeController, dict[str, str]]:
        index = self.select(x0)
        return self.local[index], {"nearest_index": str(index)}
