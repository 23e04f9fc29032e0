"""Where the learner's samples come from (step 3 of Algorithm 1).

`SampleSource.collect(policy, requests)` runs one episode per request and
returns the recorded `Sample`s in request order. Two implementations give the
same samples for the same seeds:

* `RosSampleSource`: through the ROS graph, as on hardware. For each worker
  namespace (a sim + controller pair) it publishes the policy on ``policy``,
  waits until the controller reports that version active, sets the sim's
  ``initial_state.*`` and the controller's ``episode.*`` parameters, calls the
  sim's ``reset`` and the controller's ``run_episode``, and takes the sample
  from ``samples``. A policy the controller refuses (its /diagnostics status
  counts the refusal and says why, at once) fails the episode with the
  controller's reason; a worker whose sim or controller leaves the ROS graph
  fails its episode as soon as the graph says so, naming the node. Workers run concurrently, one thread each; they may be on
  other machines of the same ROS domain. A hand that cannot reset itself is
  brought back by the sim's homing controller (the reset answer's ``method`` is
  ``homing``); in a task with an object a person must then put the object in
  place, and the worker waits at its `PlacementGate` until they confirm.
* `InProcessSampleSource` (module `inprocess`): a driver and the controller's
  episode runner in this process, for fast batch evaluation.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

from adroit_msgs_py.payloads import Sample
from adroit_sim_node.settings import SimSettings

from adroit_msgs_py import names, qos

RESET_HOMING = "homing"
"""The reset answer's ``method`` when the sim brought the hand back itself (the driver cannot reset)."""
STATUS_WAIT_S = 5.0
"""How long `RosWorker.wait_ready` waits for the controller's first /diagnostics status (it
publishes one every second by default, and at once on a refusal): the refusal count that a
policy's refusal is told by. Without one, refusals are told by the count's first rise."""
GRAPH_CHECK_S = 0.5
"""How often a waiting worker looks for its nodes in the ROS graph."""
GRAPH_GRACE_S = 1.0
"""How long a node must be missing from the graph before a worker fails: discovery may lag."""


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


class PlacementGate:
    """Where workers wait for a person to place the object after a homing reset (ROS-free).

    A worker calls `wait` with its namespace; `confirm` (the learner's ``~/confirm_reset``
    service) releases every worker waiting then; `close`, or `alive` turning False (the ROS
    context shut down), releases them with an EpisodeError. A person may take long: there is
    no time limit. `on_change` is called with the namespaces waiting whenever they change.
    """

    def __init__(self, on_change: Callable[[list[str]], None] = lambda waiting: None,
                 alive: Callable[[], bool] = lambda: True):
        self._on_change = on_change
        self._alive = alive
        self._cond = threading.Condition()
        self._waiting: list[str] = []
        self._round = 0
        self._closed = False

    @property
    def waiting(self) -> list[str]:
        """The namespaces whose next episode waits for the object, in the order they asked."""
        with self._cond:
            return list(self._waiting)

    def wait(self, namespace: str) -> None:
        """Block until a person confirms the object is in place (EpisodeError if closed first)."""
        with self._cond:
            if self._closed:
                raise EpisodeError(f"{namespace}: stopped while waiting for the object to be placed")
            self._waiting.append(namespace)
            round_ = self._round
        self._on_change(self.waiting)
        with self._cond:
            while self._round == round_ and not self._closed and self._alive():
                self._cond.wait(timeout=0.5)
            released = self._round != round_
            if not released and namespace in self._waiting:
                self._waiting.remove(namespace)
        if not released:
            raise EpisodeError(f"{namespace}: stopped while waiting for the object to be placed")

    def confirm(self) -> list[str]:
        """Release every waiting worker; returns their namespaces (empty: nobody was waiting)."""
        with self._cond:
            released, self._waiting = self._waiting, []
            if released:
                self._round += 1
                self._cond.notify_all()
        if released:
            self._on_change([])
        return released

    def close(self) -> None:
        """Release every waiting worker with an EpisodeError; later waits fail at once."""
        with self._cond:
            self._closed = True
            self._waiting = []
            self._cond.notify_all()


def parameter_msgs(values: dict[str, object]):
    """rcl_interfaces Parameter messages for `values`."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]


class RosWorker:
    """The learner's handles on one sim + controller pair in `namespace`.

    `placement`: where to wait for the object after a homing reset (None: never wait, a task
    without an object). Every wait also ends, with an EpisodeError, when the controller refuses
    the policy sent or when a node seen by `wait_ready` has left the ROS graph."""

    def __init__(self, node, namespace: str, timeout_s: float = 120.0, placement: PlacementGate | None = None):
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.srv import GetParameters, SetParameters
        from std_msgs.msg import Float64MultiArray
        from adroit_policy_node.episode_action import episode_client
        from std_srvs.srv import Trigger

        ns = namespace.rstrip("/")
        self.namespace, self.node, self.timeout_s = namespace, node, timeout_s
        self.placement = placement
        self._policy_pub = node.create_publisher(Float64MultiArray, f"{ns}/{names.POLICY}", qos.POLICY)
        self._reset = node.create_client(Trigger, f"{ns}/{names.RESET}")
        self._episodes = episode_client(node, f"{ns}/{names.RUN_EPISODE}")
        self._sim_params = node.create_client(SetParameters, f"{ns}/{names.SIM_NODE}/set_parameters")
        self._ctl_params = node.create_client(SetParameters, f"{ns}/{names.POLICY_NODE}/set_parameters")
        self._ctl_get = node.create_client(GetParameters, f"{ns}/{names.POLICY_NODE}/get_parameters")
        self._samples: queue.Queue = queue.Queue()
        node.create_subscription(Float64MultiArray, f"{ns}/{names.SAMPLES}", self._samples.put, qos.SAMPLES)
        self._sent_version: int | None = None
        # The controller's /diagnostics status (its name is its fully qualified node name).
        self._controller_name = f"{ns}/{names.POLICY_NODE}"
        self._status_lock = threading.Lock()
        self._refused: int | None = None  # the controller's policies_refused count, last seen
        self._last_refusal = ""
        self._refused_before: int | None = None  # the count when the policy in flight was sent
        node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, qos.DIAGNOSTICS)
        self._graph_nodes: list[tuple[str, str]] = []  # the worker's nodes seen in the graph by wait_ready
        self._missing_since: float | None = None
        self._graph_checked = 0.0

    def wait_ready(self) -> None:
        """Wait until the worker's services exist (its nodes have started), then briefly for the
        controller's first status, and note which of the worker's nodes the graph holds."""
        for client in (self._reset, self._sim_params, self._ctl_params, self._ctl_get):
            if not client.wait_for_service(timeout_sec=self.timeout_s):
                self._check_alive()  # the wait also ends at a shutdown
                raise EpisodeError(f"{self.namespace}: service {client.srv_name} not available")
        if not self._episodes.wait_for_server(timeout_sec=self.timeout_s):
            self._check_alive()
            raise EpisodeError(f"{self.namespace}: action {names.RUN_EPISODE} not available")
        deadline = time.monotonic() + min(STATUS_WAIT_S, self.timeout_s)
        while self._refused_count() is None and time.monotonic() < deadline:
            self._check_alive()
            time.sleep(0.01)
        # Their services answer, so both nodes run; the graph may list their names a moment later.
        ns = self.namespace.rstrip("/") or "/"
        expected = [(n, ns) for n in (names.SIM_NODE, names.POLICY_NODE)]
        deadline = time.monotonic() + min(STATUS_WAIT_S, self.timeout_s)
        while True:
            present = set(self.node.get_node_names_and_namespaces())
            if all(e in present for e in expected) or time.monotonic() > deadline:
                break
            self._check_alive()
            time.sleep(0.05)
        self._graph_nodes = [e for e in expected if e in present]

    def _check_alive(self) -> None:
        """Raise ExternalShutdownException once the node's context is shut down (SIGINT, SIGTERM)."""
        if not self.node.context.ok():
            from rclpy.executors import ExternalShutdownException

            raise ExternalShutdownException()

    def _check_graph(self) -> None:
        """EpisodeError once a node of this worker has been missing from the ROS graph for
        `GRAPH_GRACE_S`: nothing it was asked will be answered (a crash, a stop)."""
        now = time.monotonic()
        if not self._graph_nodes or now - self._graph_checked < GRAPH_CHECK_S:
            return
        self._graph_checked = now
        present = set(self.node.get_node_names_and_namespaces())
        missing = [f"{ns.rstrip('/')}/{n}" for n, ns in self._graph_nodes if (n, ns) not in present]
        if not missing:
            self._missing_since = None
        elif self._missing_since is None:
            self._missing_since = now
        elif now - self._missing_since >= GRAPH_GRACE_S:
            raise EpisodeError(f"{self.namespace}: {', '.join(missing)} left the ROS graph")

    def _wait_step(self) -> None:
        """One step of any wait: stop at a shutdown, fail if a node left the graph."""
        self._check_alive()
        self._check_graph()

    # -------------------------------------------------- the controller's status
    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name != self._controller_name:
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                refused = int(values["policies_refused"])
            except (KeyError, ValueError):
                continue
            with self._status_lock:
                self._refused, self._last_refusal = refused, values.get("last_refusal", "")
                if self._refused_before is None:  # no count before the send: this is the first
                    self._refused_before = refused

    def _refused_count(self) -> int | None:
        with self._status_lock:
            return self._refused

    def _refusal(self) -> str | None:
        """The controller's reason if it refused a policy since the one in flight was sent."""
        with self._status_lock:
            if self._refused is not None and self._refused_before is not None \
                    and self._refused > self._refused_before:
                return self._last_refusal or "no reason given"
        return None

    def _wait_until(self, done: Callable[[], bool], failure: str) -> None:
        """Poll `done` until true; EpisodeError "`failure` in `timeout_s` s" past the time limit
        (and whatever `_wait_step` raises)."""
        deadline = time.monotonic() + self.timeout_s
        while not done():
            self._wait_step()
            if time.monotonic() > deadline:
                raise EpisodeError(f"{self.namespace}: {failure} in {self.timeout_s} s")
            time.sleep(0.001)

    def _call(self, client, request):
        future = client.call_async(request)
        self._wait_until(future.done, f"{client.srv_name} did not answer")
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
        """Publish `policy` and wait until the controller reports its version active; EpisodeError
        with the controller's reason as soon as it reports a refusal instead."""
        if self._sent_version != policy.version:
            with self._status_lock:
                self._refused_before = self._refused
            self._policy_pub.publish(policy.to_msg())
            self._sent_version = policy.version
        deadline = time.monotonic() + self.timeout_s
        while self._active_version() != policy.version:
            self._wait_step()
            refusal = self._refusal()
            if refusal is not None:
                raise EpisodeError(f"{self.namespace}: the controller refused policy version {policy.version}: "
                                   f"{refusal}")
            if time.monotonic() > deadline:
                raise EpisodeError(f"{self.namespace}: controller did not take policy version {policy.version}")
            time.sleep(0.01)

    def reset(self) -> dict:
        """Call the sim's reset and return its answer; after a homing reset, with a `placement`
        gate, wait until a person has placed the object. Reset answers may take seconds (homing)."""
        from std_srvs.srv import Trigger

        reset = self._call(self._reset, Trigger.Request())
        if not reset.success:
            raise EpisodeError(f"{self.namespace}: reset refused: {reset.message}")
        try:
            answer = json.loads(reset.message)
        except ValueError:
            answer = {}
        answer = answer if isinstance(answer, dict) else {}
        if answer.get("method") == RESET_HOMING and self.placement is not None:
            self.placement.wait(self.namespace)
        return answer

    def run(self, policy, request: EpisodeRequest) -> Sample:
        """Reset the sim to the request's initial state and run one episode."""
        self.set_parameters(names.SIM_NODE, request.sim_parameters())
        self.set_parameters(names.POLICY_NODE, {
            names.PARAM_EPISODE_TICKS: int(policy.horizon),
            names.PARAM_EPISODE_NOISE_SEED: int(request.noise_seed),
            names.PARAM_EPISODE_NOISE_SCALE: float(request.noise_scale),
            names.PARAM_EPISODE_NOISE_SIGMA: float(request.noise_sigma),
        })
        self.send_policy(policy)
        self.reset()
        ok, summary = self._run_episode(policy.version)
        if not ok:
            raise EpisodeError(f"{self.namespace}: episode fault: {summary['fault']}")
        return self._take_sample(summary["sample_id"])

    def _run_episode(self, policy_version: int) -> tuple[bool, dict]:
        """The controller's run_episode action for `policy_version`: (success, summary). A wait
        that ends early (a shutdown, a node gone, the time limit) cancels the goal."""
        from adroit_policy_node.episode_action import EpisodeGoal

        goal = EpisodeGoal(self._episodes, policy_version)
        try:
            self._wait_until(goal.done, "the episode did not end")
        except BaseException:
            goal.cancel()
            raise
        return goal.result()

    def _take_sample(self, sample_id: str) -> Sample:
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            self._wait_step()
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
    futures that the executor completes). `placement`: see `RosWorker`.
    """

    def __init__(self, node, namespaces: Sequence[str], timeout_s: float = 120.0,
                 placement: PlacementGate | None = None):
        if not namespaces:
            raise ValueError("workers: expected at least one worker namespace")
        self.placement = placement
        self.workers = [RosWorker(node, ns, timeout_s, placement) for ns in namespaces]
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
        if self.placement is not None:
            self.placement.close()  # a worker waiting for a person must not hold the shutdown
        self._pool.shutdown(wait=True)
