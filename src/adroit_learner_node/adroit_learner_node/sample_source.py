"""Where the learner's samples come from (step 3 of Algorithm 1).

`SampleSource.collect(policy, requests)` runs one episode per request and
returns the recorded `Sample`s in request order. Two implementations give the
same samples for the same seeds:

* `RosSampleSource`: through the ROS graph, as on hardware. For each worker
  namespace (a sim + controller pair) it publishes the policy on ``policy``,
  waits until the controller reports that version active, sets the sim's
  ``initial_state.*`` and the controller's ``episode.*`` parameters, calls the
  sim's ``reset`` and the controller's ``run_episode``, and takes the sample
  from ``samples``. Workers run concurrently, one thread each; they may be on
  other machines of the same ROS domain.
* `InProcessSampleSource` (module `inprocess`): a driver and the controller's
  episode runner in this process, for fast batch evaluation.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

from adroit_msgs_py import names, qos
from adroit_msgs_py.payloads import Sample
from adroit_sim_node.settings import SimSettings


@dataclass(frozen=True)
class EpisodeRequest:
    """One episode to run.

    Attributes:
        noise_seed: seed of the controller's exploration noise.
        noise_scale: multiplier of the policy's covariance (0 = mean actions only).
        init_seed: seed of the initial-state perturbation.
        init_noise_fraction: perturbation as a fraction of each state variable's range.
        heading_rad: the tube's initial heading (rad), or None for the sim's own
            (``initial_state.heading_rad``: the task's).
        noise_sigma: smoothing of the exploration noise, in steps (paper: 2).
    """

    noise_seed: int
    noise_scale: float = 1.0
    init_seed: int = 0
    init_noise_fraction: float = 0.0
    heading_rad: float | None = None
    noise_sigma: float = 2.0

    def sim_settings(self, sim: SimSettings) -> SimSettings:
        """`sim` with this episode's initial state: its seed, noise fraction and, if given, heading."""
        heading = sim.heading_rad if self.heading_rad is None else float(self.heading_rad)
        return replace(sim, seed=int(self.init_seed), noise_fraction=float(self.init_noise_fraction),
                       heading_rad=heading)

    def sim_parameters(self) -> dict[str, object]:
        """The sim's ``initial_state.*`` parameter values this episode sets (as `sim_settings`)."""
        values: dict[str, object] = {names.PARAM_INITIAL_SEED: int(self.init_seed),
                                     names.PARAM_INITIAL_NOISE: float(self.init_noise_fraction)}
        if self.heading_rad is not None:
            values[names.PARAM_INITIAL_HEADING] = float(self.heading_rad)
        return values


class EpisodeError(RuntimeError):
    """An episode could not be run or returned no usable sample."""


class SampleSource(ABC):
    """Runs episodes of a policy; see the module docstring."""

    @abstractmethod
    def collect(self, policy, requests: Sequence[EpisodeRequest]) -> list[Sample | EpisodeError]:
        """One `Sample` per request, in order, or the `EpisodeError` of an episode that failed."""

    def close(self) -> None:
        """Release workers."""


def parameter_msgs(values: dict[str, object]):
    """rcl_interfaces Parameter messages for `values`."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]


class RosWorker:
    """The learner's handles on one sim + controller pair in `namespace`."""

    def __init__(self, node, namespace: str, timeout_s: float = 120.0):
        from rcl_interfaces.srv import GetParameters, SetParameters
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger

        ns = namespace.rstrip("/")
        self.namespace, self.node, self.timeout_s = namespace, node, timeout_s
        self._policy_pub = node.create_publisher(Float64MultiArray, f"{ns}/{names.POLICY}", qos.POLICY)
        self._reset = node.create_client(Trigger, f"{ns}/{names.RESET}")
        self._run = node.create_client(Trigger, f"{ns}/{names.RUN_EPISODE}")
        self._sim_params = node.create_client(SetParameters, f"{ns}/{names.SIM_NODE}/set_parameters")
        self._ctl_params = node.create_client(SetParameters, f"{ns}/{names.POLICY_NODE}/set_parameters")
        self._ctl_get = node.create_client(GetParameters, f"{ns}/{names.POLICY_NODE}/get_parameters")
        self._samples: queue.Queue = queue.Queue()
        node.create_subscription(Float64MultiArray, f"{ns}/{names.SAMPLES}", self._samples.put, qos.SAMPLES)
        self._sent_version: int | None = None

    def wait_ready(self) -> None:
        """Wait until the worker's services exist (its nodes have started)."""
        for client in (self._reset, self._run, self._sim_params, self._ctl_params, self._ctl_get):
            if not client.wait_for_service(timeout_sec=self.timeout_s):
                raise EpisodeError(f"{self.namespace}: service {client.srv_name} not available")

    def _call(self, client, request):
        future = client.call_async(request)
        deadline = time.monotonic() + self.timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise EpisodeError(f"{self.namespace}: {client.srv_name} did not answer in {self.timeout_s} s")
            time.sleep(0.001)
        return future.result()

    def set_parameters(self, which: str, values: dict[str, object]) -> None:
        from rcl_interfaces.srv import SetParameters

        client = self._sim_params if which == names.SIM_NODE else self._ctl_params
        result = self._call(client, SetParameters.Request(parameters=parameter_msgs(values)))
        refused = [(p.name, r.reason) for p, r in zip(parameter_msgs(values), result.results) if not r.successful]
        if refused:
            raise EpisodeError(f"{self.namespace}/{which}: parameters refused: {refused}")

    def _active_version(self) -> int:
        from rcl_interfaces.srv import GetParameters

        result = self._call(self._ctl_get, GetParameters.Request(names=[names.PARAM_POLICY_VERSION]))
        return int(result.values[0].integer_value)

    def send_policy(self, policy) -> None:
        """Publish `policy` and wait until the controller reports its version active."""
        if self._sent_version != policy.version:
            self._policy_pub.publish(policy.to_msg())
            self._sent_version = policy.version
        deadline = time.monotonic() + self.timeout_s
        while self._active_version() != policy.version:
            if time.monotonic() > deadline:
                raise EpisodeError(f"{self.namespace}: controller did not take policy version {policy.version}")
            time.sleep(0.01)

    def run(self, policy, request: EpisodeRequest) -> Sample:
        """Reset the sim to the request's initial state and run one episode."""
        from std_srvs.srv import Trigger

        self.set_parameters(names.SIM_NODE, request.sim_parameters())
        self.set_parameters(names.POLICY_NODE, {
            names.PARAM_EPISODE_TICKS: int(policy.horizon),
            names.PARAM_EPISODE_NOISE_SEED: int(request.noise_seed),
            names.PARAM_EPISODE_NOISE_SCALE: float(request.noise_scale),
            names.PARAM_EPISODE_NOISE_SIGMA: float(request.noise_sigma),
        })
        self.send_policy(policy)
        reset = self._call(self._reset, Trigger.Request())
        if not reset.success:
            raise EpisodeError(f"{self.namespace}: reset refused: {reset.message}")
        answer = self._call(self._run, Trigger.Request())
        if not answer.success:
            raise EpisodeError(f"{self.namespace}: run_episode refused: {answer.message}")
        summary = json.loads(answer.message)
        if summary.get("fault"):
            raise EpisodeError(f"{self.namespace}: episode fault: {summary['fault']}")
        return self._take_sample(summary["sample_id"])

    def _take_sample(self, sample_id: str) -> Sample:
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            try:
                msg = self._samples.get(timeout=0.5)
            except queue.Empty:
                continue
            try:
                sample = Sample.from_msg(msg)
            except ValueError as exc:
                raise EpisodeError(f"{self.namespace}: malformed sample: {exc}") from exc
            if sample.sample_id == sample_id:
                return sample
        raise EpisodeError(f"{self.namespace}: sample {sample_id} did not arrive")


def _attempt(run, policy, request: EpisodeRequest) -> Sample | EpisodeError:
    try:
        return run(policy, request)
    except EpisodeError as exc:
        return exc


class RosSampleSource(SampleSource):
    """Samples through the ROS graph, from every worker namespace concurrently.

    `node` must be spun by an executor in another thread (the calls here wait on
    futures that the executor completes).
    """

    def __init__(self, node, namespaces: Sequence[str], timeout_s: float = 120.0):
        if not namespaces:
            raise ValueError("workers: expected at least one worker namespace")
        self.workers = [RosWorker(node, ns, timeout_s) for ns in namespaces]
        self._pool = ThreadPoolExecutor(max_workers=len(self.workers))
        self._locks = [threading.Lock() for _ in self.workers]

    def wait_ready(self) -> None:
        for worker in self.workers:
            worker.wait_ready()

    def collect(self, policy, requests: Sequence[EpisodeRequest]) -> list[Sample | EpisodeError]:
        def run_share(w: int) -> list[tuple[int, Sample | EpisodeError]]:
            with self._locks[w]:
                return [(i, _attempt(self.workers[w].run, policy, r))
                        for i, r in enumerate(requests) if i % len(self.workers) == w]

        futures = [self._pool.submit(run_share, w) for w in range(len(self.workers))]
        results = dict(pair for f in futures for pair in f.result())
        return [results[i] for i in range(len(requests))]

    def close(self) -> None:
        self._pool.shutdown(wait=True)
