"""Bring a graph of node processes up and down, as `ros2 run` and `ros2 launch` would.

Each node runs as its own process from ``<prefix>/lib/<pkg>/<exe>`` (found
through the ament index), with ``--ros-args`` for namespace and parameters, and
its output in a log file. `Graph` is a context manager: on exit, normal or not,
every process gets SIGINT (the Ctrl-C of a user) and, if it does not exit in
time, SIGKILL; and if the launching process is itself killed (kill -9), the
kernel kills its nodes too, so no node outlives the command that started it.
Every node gets the loopback-only exposure of `adroit_msgs_py.dds` unless the
user widened discovery.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path

from adroit_msgs_py import dds, names


PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child: get SIGKILL when the launching process dies, even by kill -9 (Linux)."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class GraphError(RuntimeError):
    """A node of the graph is missing or died."""


def executable_path(package: str, executable: str) -> Path:
    """``<prefix>/lib/<package>/<executable>`` from the ament index."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, KeyError, ValueError) as exc:
        raise GraphError(
            f"package {package!r} is not in the ament index (AMENT_PREFIX_PATH="
            f"{os.environ.get('AMENT_PREFIX_PATH', '')!r}); run `source env.sh`"
        ) from exc
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise GraphError(f"executable {path} is missing; run `make setup`")
    return path


def ros_arg_value(value: object) -> str:
    """A Python value as the YAML text of ``-p name:=value``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"'{v}'" if isinstance(v, str) else str(v) for v in value) + "]"
    if isinstance(value, str) and value == "":
        return "''"
    return str(value)


def worker_namespaces(count: int, base: str = names.DEFAULT_NAMESPACE) -> list[str]:
    """One namespace per sim + controller pair: ``/adroit`` alone, or ``/adroit/w0`` ... ."""
    if count < 1:
        raise ValueError(f"workers: expected at least 1, got {count}")
    return [base] if count == 1 else [f"{base}/w{i}" for i in range(count)]


STACK_DUMP_S = 0.5
"""How long a node that did not stop is given to write its stacks before the SIGKILL."""


class NodeProcess:
    """One node process; output goes to `log_path`."""

    def __init__(self, package: str, executable: str, namespace: str, params: Mapping[str, object],
                 log_path: Path, env: Mapping[str, str] | None = None):
        self.label = f"{namespace}/{executable}"
        self.log_path = log_path
        cmd = [str(executable_path(package, executable)), "--ros-args", "-r", f"__ns:={namespace}"]
        for name, value in params.items():
            cmd += ["-p", f"{name}:={ros_arg_value(value)}"]
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log_path, "ab")
        self._interrupted = False
        self.proc = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True,
            preexec_fn=_die_with_parent,
            env=dds.exposure_environment({**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}),
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, lines: int = 20) -> str:
        self._log.flush()
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])

    def interrupt(self) -> None:
        """Send SIGINT once (the node shuts down cleanly); `stop` waits for it."""
        if self.alive() and not self._interrupted:
            self._interrupted = True
            os.killpg(self.proc.pid, signal.SIGINT)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGINT, then SIGKILL if the node has not ended within `timeout` s (named on stderr)."""
        self.interrupt()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.kill(self.proc.pid, signal.SIGUSR1)  # its threads' stacks into its log (node_main)
            time.sleep(STACK_DUMP_S)
            print(f"node {self.label} did not stop within {timeout:g} s of SIGINT; killed. "
                  f"Its log, {self.log_path}, ends:\n{self.tail()}", file=sys.stderr, flush=True)
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout)
        self._log.close()


class Graph:
    """A set of node processes started together and always stopped together."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.processes: list[NodeProcess] = []

    def start(self, package: str, executable: str, namespace: str,
              params: Mapping[str, object] | None = None) -> NodeProcess:
        tag = namespace.strip("/").replace("/", "_") or "root"
        proc = NodeProcess(package, executable, namespace, params or {},
                           self.log_dir / f"{tag}_{executable}.log")
        self.processes.append(proc)
        return proc

    def check(self) -> None:
        """Raise GraphError naming any node that has exited, with the end of its log."""
        for proc in self.processes:
            if not proc.alive():
                raise GraphError(
                    f"node {proc.label} exited with code {proc.proc.returncode}; "
                    f"log {proc.log_path}:\n{proc.tail()}"
                )

    def stop(self) -> None:
        """Interrupt every node at once, then wait for each: the graph stops as fast as its slowest node."""
        for proc in reversed(self.processes):
            proc.interrupt()
        for proc in reversed(self.processes):
            proc.stop()

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_until(predicate, timeout: float, graph: Graph | None = None, period: float = 0.05) -> bool:
    """Poll `predicate` for up to `timeout` s, failing fast if a node of `graph` died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if graph is not None:
            graph.check()
        time.sleep(period)
    return bool(predicate())
