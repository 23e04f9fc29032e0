"""Test harness for real ROS 2 graphs: isolated domains, node processes, an in-test rclpy node.

Every test that touches ROS gets its own ROS_DOMAIN_ID with discovery limited
to localhost, so tests never see each other's nodes (docs/architecture.md, Tests).
Node processes are started exactly as a user's `ros2 run` would start them:
the executable in ``<venv>/lib/<pkg>/<exe>`` with ``--ros-args``.
"""

from __future__ import annotations

import itertools
import os
import random
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from adroit_learner_node.launcher import NodeProcess as LaunchedNode

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)

_domain_counter = itertools.count()


_SESSION_OFFSET = random.SystemRandom().randrange(1000)
"""Random per test process, so two test sessions on one machine rarely share a domain."""

TEST_DOMAINS = range(1, 40)
"""Domains of single tests (released at the end of each test, so reuse after wrapping is safe)."""
MODULE_DOMAINS = range(40, 100)
"""Domains of graphs that live for a whole test module (see `allocate_module_domain_id`)."""
_module_counter = itertools.count()


def _pick(domains: range, index: int) -> int:
    return domains[(_SESSION_OFFSET + index) % len(domains)]


def allocate_domain_id() -> int:
    """A domain id for one test, distinct from the previous ones of this process and from module graphs."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    worker_index = int(worker[2:]) if worker.startswith("gw") else 0
    return _pick(TEST_DOMAINS, worker_index * 13 + next(_domain_counter))


def allocate_module_domain_id() -> int:
    """A domain id for a graph shared by the tests of one module, apart from every single test's."""
    return _pick(MODULE_DOMAINS, next(_module_counter))


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process in `domain_id`, with the venv's ament index.

    A PYTHONPATH in `extra` goes before the test process's own, not in its place: the node
    finds the test's modules and runs the same code as the test (a worktree's, say).
    """
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
        MUJOCO_GL=env.get("MUJOCO_GL", "egl"),
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["PATH"] = f"{VENV / 'bin'}:{env.get('PATH', '')}"
    if extra:
        inherited = env.get("PYTHONPATH", "")
        env.update(extra)
        if "PYTHONPATH" in extra and inherited:
            env["PYTHONPATH"] = f"{extra['PYTHONPATH']}{os.pathsep}{inherited}"
    return env


class NodeProcess(LaunchedNode):
    """One `ros2 run PKG EXE` process in `domain_id`, its output captured to a temporary log file.

    The product's launcher (`adroit_learner_node.launcher.NodeProcess`) with the
    test's isolated ROS environment.
    """

    def __init__(self, package: str, executable: str, domain_id: int, namespace: str = "/adroit",
                 params: Mapping[str, object] | None = None, env: Mapping[str, str] | None = None):
        self.name = f"{package}/{executable}"
        fd, log = tempfile.mkstemp(prefix=f"{executable}-", suffix=".log")
        os.close(fd)
        super().__init__(package, executable, namespace, params or {}, Path(log), env=ros_env(domain_id, env))

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)


class TestNode:
    """An rclpy node in the test process, on its own context and spinning thread."""

    __test__ = False  # a helper, not a test class for pytest to collect

    def __init__(self, domain_id: int, name: str = "test_client", namespace: str = "/adroit"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from adroit_msgs_py.node_main import BackgroundSpinner

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        # One thread: no callback of a test blocks (tests wait on futures from their own
        # thread), and rclpy's multi-threaded executor adds up to ~100 ms per message here.
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinner = BackgroundSpinner(self.executor).start()

    def collect(self, msg_type, topic: str, qos) -> list:
        """Subscribe to `topic`; returns the list that received messages are appended to."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def call(self, srv_type, name: str, request=None, timeout: float = 30.0):
        """Call a service and wait for its response (asserting it arrives)."""
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        future = client.call_async(request if request is not None else srv_type.Request())
        assert wait_for(future.done, timeout), f"service {name} did not answer in {timeout} s"
        return future.result()

    def close(self) -> None:
        import rclpy

        self._spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wait_for(predicate: Callable[[], bool], timeout: float = 20.0, period: float = 0.01) -> bool:
    """Poll `predicate` until it holds or `timeout` s pass; returns whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
