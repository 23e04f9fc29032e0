"""Two real processes exchange a message of each codec over Fast DDS in an isolated ROS domain."""

import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from codec_cases import CASES
from rosgraph import ros_env, wait_for
from adroit_msgs_py import qos

HERE = Path(__file__).resolve().parent


@pytest.mark.graph
def test_every_codec_crosses_a_process_boundary(ros_node, domain_id):
    env = ros_env(domain_id, {"PYTHONPATH": f"{HERE}:{os.environ.get('PYTHONPATH', '')}"})
    assert env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"
    peer = subprocess.Popen([sys.executable, str(HERE / "codec_echo.py")], env=env, cwd=HERE,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for kind, case in CASES.items():
            received = ros_node.collect(case.msg_type, f"codec_out/{kind}", qos.SAMPLES)
            pub = ros_node.node.create_publisher(case.msg_type, f"codec_in/{kind}", qos.SAMPLES)
            msg = case.encode(case.value)

            def echoed():
                if not received:
                    pub.publish(msg)
                    time.sleep(0.2)
                return bool(received)

            assert wait_for(echoed, timeout=60), f"{kind}: no echo from the peer process"
            assert case.same(case.decode(received[0]), case.value), kind
    finally:
        out = stop_peer(peer)
    assert "Traceback" not in out, out


def stop_peer(peer: subprocess.Popen, timeout: float = 20.0) -> str:
    """SIGTERM, then SIGKILL if the peer has not exited in `timeout` s (as the launcher does).

    What this test checks is the exchange; a rare hang in rclpy's shutdown of the
    peer is not, so it is reported as a warning rather than failing the codecs.
    """
    peer.terminate()
    try:
        return peer.communicate(timeout=timeout)[0]
    except subprocess.TimeoutExpired:
        peer.kill()
        out = peer.communicate()[0]
        warnings.warn(f"the codec peer did not exit {timeout:.0f} s after SIGTERM and was killed")
        return out
