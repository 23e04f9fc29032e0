"""`InProcessSampleSource`: episodes on a simulated driver in this process, no ROS.

It opens the driver exactly as a sim node with the same `SimSettings` would
(`adroit_sim_node.settings.open_driver`), resets it as the node's ``reset`` does
after the learner has set ``initial_state.*`` (`reset`: the request's initial
state, `EpisodeRequest.sim_settings`, draw 0), and runs the controller's own
`EpisodeRunner` through `run_driver_episode`, so for the same seeds it records
the same samples as `RosSampleSource` through the lockstep graph.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.payloads import Sample
from adroit_learner_node.sample_source import EpisodeError, EpisodeRequest, SampleSource
from adroit_policy_node.episode import EpisodeConfig, PolicyFault, run_driver_episode
from adroit_policy_node.factory import build_controller
from adroit_sim_node.settings import SimSettings, open_driver


class InProcessSampleSource(SampleSource):
    """One driver in this process, opened with a task's sim settings.

    Args:
        sim: the settings (e.g. a task's).
        layout: the state layout the controller assembles.
        driver: a driver name that replaces the settings' (None: theirs, "mujoco" by default).
    """

    def __init__(self, sim: SimSettings, layout: StateLayout, driver: str | None = None):
        if not isinstance(sim, SimSettings):
            raise TypeError(f"sim: expected SimSettings, got {type(sim).__name__}")
        self.settings = sim if driver is None else replace(sim, driver=driver)
        self.layout = layout
        self.driver = open_driver(self.settings)
        self._count = 0

    def reset(self, request: EpisodeRequest) -> None:
        """Restore the request's initial state, as the sim node's first reset after the
        learner has set its ``initial_state.*`` parameters (draw 0)."""
        self.driver.reset(request.sim_settings(self.settings).initial_state(draw=0))

    def run(self, policy, request: EpisodeRequest, sample_id: str | None = None) -> Sample:
        """One episode of `policy` from the request's initial state."""
        self.reset(request)
        controller = build_controller(policy, self.layout)
        config = EpisodeConfig(ticks=policy.horizon, noise_seed=int(request.noise_seed),
                               noise_scale=float(request.noise_scale), noise_sigma=float(request.noise_sigma))
        self._count += 1
        try:
            return run_driver_episode(self.driver, controller, self.layout, config,
                                      sample_id or f"inproc-{self._count}")
        except PolicyFault as exc:
            raise EpisodeError(str(exc)) from exc

    def collect(self, policy, requests: Sequence[EpisodeRequest]) -> list[Sample | EpisodeError]:
        results: list[Sample | EpisodeError] = []
        for request in requests:
            try:
                results.append(self.run(policy, request))
            except EpisodeError as exc:
                results.append(exc)
        return results

    def close(self) -> None:
        self.driver.deactivate()
