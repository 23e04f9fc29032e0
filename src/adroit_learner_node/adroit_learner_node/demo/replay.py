"""Demonstrations as the learner uses them: loaded from a recording, and replayed open-loop.

`load_demo(path)` is `load_demonstration(path)` (the tube's initial heading the
exact value the scripted operator's recording stores, else its heading in the
first frame) cut to the script's length when the recording stores it
(`STEPS_KEY`): the recording may run on past it. `replay_policy(demo)` is the
demonstration's control trajectory as a controller: K = 0, k_t = u_t, no
covariance, i.e. the recorded valve commands played open-loop.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT, N_CYLINDERS
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node.demo.loader import load_demonstration
from adroit_learner_node.demo.topics import STEPS_KEY
from adroit_learner_node.demo.trajectory import DemoTrajectory


def load_demo(path: str | Path, dt: float = CONTROL_PERIOD_S) -> DemoTrajectory:
    """The demonstration in the recording at `path` (raises ValueError naming the file)."""
    demo = load_demonstration(path, HAND_OBJECT, dt)
    if STEPS_KEY not in demo.metadata:
        return demo
    steps = int(demo.metadata[STEPS_KEY])
    if demo.T < steps:
        raise ValueError(f"{path}: holds {demo.T} control steps, its metadata says {steps}")
    return demo.trimmed(steps)


def replay_policy(demo: DemoTrajectory) -> LinearGaussianPolicy:
    """The demonstration's (T, 40) valve commands as an open-loop controller."""
    u = np.asarray(demo.u, dtype=float)
    if u.ndim != 2 or u.shape[1] != N_CYLINDERS:
        raise ValueError(f"demonstration controls: expected (T, {N_CYLINDERS}), got {u.shape}")
    T, dx = len(u), demo.layout.dim
    return LinearGaussianPolicy(K=np.zeros((T, N_CYLINDERS, dx)), k=u.copy(),
                                chol=np.zeros((T, N_CYLINDERS, N_CYLINDERS)), dt=demo.dt)
