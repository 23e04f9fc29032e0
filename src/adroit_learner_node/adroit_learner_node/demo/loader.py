"""Loading a recorded demonstration: a rosbag2 MCAP recording onto the controller's grid.

`load_demonstration(path)` reads and validates the recording, a rosbag2 MCAP file
or a rosbag2 directory (`demo.recording`: refused, with a ValueError naming the
file, unless it is a finished rosbag2 MCAP recording), decoding only the
demonstration topics (`topics.DEMO_TOPICS` in the graph's namespace: any other
topic is skipped unread, whatever its schema), then validates every message of
those topics, naming the topic of a message that breaks the contract, and
resamples them by zero-order hold onto the controller's grid ``t_k = t_0 + k*dt``
(`demo.resample`, whose docstring gives the rules), and returns the
`DemoTrajectory`.
"""

from __future__ import annotations

from pathlib import Path

from adroit_msgs_py import names
from adroit_msgs_py.layout import HAND_OBJECT, StateLayout
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node.demo.recording import RecordingError, load_recording
from adroit_learner_node.demo.resample import demonstration
from adroit_learner_node.demo.topics import DEMO_TOPICS, NAMESPACE_KEY, resolve
from adroit_learner_node.demo.trajectory import DemoTrajectory

_NS_PER_S = 1_000_000_000


def load_demonstration(path: str | Path, layout: StateLayout = HAND_OBJECT, dt: float = CONTROL_PERIOD_S,
                       namespace: str | None = None) -> DemoTrajectory:
    """A recorded demonstration resampled to the controller's grid.

    Args:
        path: a recording by `adroit demo record`, or by ``ros2 bag record -s mcap`` (its
            directory, or the ``.mcap`` file in it).
        layout: state layout of x (HAND_OBJECT needs the mocap pose and twist).
        dt: grid period, s (the controller's period).
        namespace: the graph's namespace; default: the one stored by the recorder, else ``/adroit``.

    Raises:
        ValueError: naming the file: not a finished rosbag2 MCAP, a required topic missing or
            empty, a message breaking the contract, time running backwards, too short, or
            (lockstep) more valve commands than frames.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")

    def graph_namespace(custom_data) -> str:
        return namespace or custom_data.get(NAMESPACE_KEY) or names.DEFAULT_NAMESPACE

    rec = load_recording(path, topics=lambda custom: {resolve(graph_namespace(custom), t.name)
                                                      for t in DEMO_TOPICS})
    ns = graph_namespace(rec.custom_data)
    try:
        return demonstration(rec, layout, int(round(dt * _NS_PER_S)), ns)
    except ValueError as err:
        raise RecordingError(f"{rec.path}: {err}") from None
