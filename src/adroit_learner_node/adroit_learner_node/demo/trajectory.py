"""The one demonstration type: a demonstration on the controller's grid.

A `DemoTrajectory` comes from a recording (`demo.loader.load_demonstration`,
`demo.replay.load_demo`) or from the scripted operator played in-process
(`demo.operator.demonstrate`). States x_t are on the grid ``t_0 .. t_T``
(T + 1 points), controls u_t on ``t_0 .. t_{T-1}`` (u_t is held over
[t_k, t_k + dt)).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT, StateLayout


@dataclass(frozen=True)
class DemoTrajectory:
    """A demonstration on the controller's grid, from a recording or in-process.

    Attributes:
        x: (T+1, layout.dim) states.
        u: (T, 40) valve commands in [-1, 1], `CYLINDER_NAMES` order.
        q_hat: (T+1, 24) the hand's joint angles, rad (the shaping cost's target pose).
        dt: grid period, s.
        heading: the tube's initial heading on the table, rad; None for a recording
            that neither stores it nor has the tube in its state layout.
        layout: the state layout of x.
        glove: (T+1, 24) glove joint angles, rad, or None (a recording without a glove).
        source: where it came from (a file name, or "in-process").
        metadata: the recording's rosbag2 ``custom_data`` ({} in-process).
        t_ns: (T+1,) int64 grid times in the hand driver's time base, ns (None in-process).
        observations: other resampled streams that were recorded: ``tactile`` (T+1, 21) N,
            ``markers`` (T+1, 2, 3) m.
        counts: messages per recorded topic.
        max_hold_s: per recorded stream, the age of the oldest sample held on the grid, s.
        namespace: where the recording's topics were read ("" in-process).
    """

    x: np.ndarray
    u: np.ndarray
    q_hat: np.ndarray
    dt: float
    heading: float | None
    layout: StateLayout = HAND_OBJECT
    glove: np.ndarray | None = None
    source: str = "in-process"
    metadata: Mapping[str, str] = field(default_factory=dict)
    t_ns: np.ndarray | None = None
    observations: Mapping[str, np.ndarray] = field(default_factory=dict)
    counts: Mapping[str, int] = field(default_factory=dict)
    max_hold_s: Mapping[str, float] = field(default_factory=dict)
    namespace: str = ""

    @property
    def T(self) -> int:
        """Number of control steps."""
        return len(self.u)

    def trimmed(self, horizon: int) -> DemoTrajectory:
        """The first `horizon` steps."""
        if not 1 <= horizon <= self.T:
            raise ValueError(f"horizon: expected 1..{self.T}, got {horizon}")
        states = slice(horizon + 1)
        return replace(
            self, x=self.x[states], u=self.u[:horizon], q_hat=self.q_hat[states],
            glove=None if self.glove is None else self.glove[states],
            t_ns=None if self.t_ns is None else self.t_ns[states],
            observations={key: value[states] for key, value in self.observations.items()},
        )


__all__ = ["DemoTrajectory"]
