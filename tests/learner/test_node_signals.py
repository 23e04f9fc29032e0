"""SIGTERM and SIGINT end every node of the graph with exit status 0 (the sim's in tests/sim)."""

from __future__ import annotations

import os
import signal

import pytest

from rosgraph import NodeProcess, TestNode, wait_for

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]

NODES = [  # package, executable, node name, parameters
    ("adroit_policy_node", "policy", "policy", {"timing": "realtime"}),
    ("adroit_policy_node", "teleop", "teleop", {"timing": "realtime"}),
    ("adroit_learner_node", "operator", "scripted_operator", {}),
    # No worker answers: the learner is stopped while it waits for one.
    ("adroit_learner_node", "learner", "learner", {"workers": ["/nobody"], "output_dir": "OUT"}),
]


@pytest.fixture(scope="module")
def observer():
    from rosgraph import allocate_module_domain_id

    domain = allocate_module_domain_id()
    node = TestNode(domain, name="signals_observer")
    yield domain, node
    node.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("package, executable, node_name, params", NODES, ids=[n[1] for n in NODES])
def test_a_node_stops_with_exit_status_0(observer, tmp_path, sig, package, executable, node_name, params):
    domain, node = observer
    params = {k: (str(tmp_path / "run") if v == "OUT" else v) for k, v in params.items()}
    ns = f"/s{sig.value}{executable}"
    proc = NodeProcess(package, executable, domain, namespace=ns, params=params)
    try:
        assert wait_for(lambda: (node_name, ns) in node.node.get_node_names_and_namespaces(), 60), proc.log()
        assert proc.alive(), proc.log()
        os.killpg(proc.proc.pid, sig)
        assert proc.proc.wait(20) == 0, proc.log()
    finally:
        proc.stop()


SECOND_SIGNAL_AFTER_S = 0.05
"""Inside the stop's cleanup or the interpreter's exit, both of which take ~0.2 s here."""


@pytest.mark.parametrize("package, executable, node_name, params", [NODES[0], NODES[3]], ids=["policy", "learner"])
def test_a_second_sigint_during_the_stop_is_ignored(observer, tmp_path, package, executable, node_name, params):
    """An impatient second Ctrl-C must not cut the cleanup short (exit -2, the valves left as they were)."""
    import time

    domain, node = observer
    params = {k: (str(tmp_path / "run") if v == "OUT" else v) for k, v in params.items()}
    ns = f"/twice{executable}"
    proc = NodeProcess(package, executable, domain, namespace=ns, params=params)
    try:
        assert wait_for(lambda: (node_name, ns) in node.node.get_node_names_and_namespaces(), 60), proc.log()
        os.killpg(proc.proc.pid, signal.SIGINT)
        time.sleep(SECOND_SIGNAL_AFTER_S)
        if proc.alive():
            os.killpg(proc.proc.pid, signal.SIGINT)
        assert proc.proc.wait(20) == 0, proc.log()
    finally:
        proc.stop()


# A signal that lands inside the node's construction (an import of mujoco, say) surfaces as that
# code's own error, chained to the KeyboardInterrupt; it is still a stop, not a crash.
SIGNAL_DURING_START_UP = """
import signal, sys, time
from adroit_msgs_py.node_main import run_node

def factory():
    try:
        # The node's own handler, as the signal reaches it before rclpy's shutdown has run.
        signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        time.sleep(5)
    except KeyboardInterrupt as exc:
        raise RuntimeError("initialization failed") from exc
    raise AssertionError("the signal did not arrive")

sys.exit(run_node(factory))
"""


def test_a_signal_during_start_up_ends_the_node_with_exit_status_0(tmp_path):
    import subprocess
    import sys

    from rosgraph import ros_env

    done = subprocess.run([sys.executable, "-c", SIGNAL_DURING_START_UP], env=ros_env(0), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "initialization failed" not in done.stderr
