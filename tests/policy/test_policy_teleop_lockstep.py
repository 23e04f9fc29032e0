"""The teleop node in lockstep: each hand frame is answered with the glove message stamped for it.

* `GloveForFrame`, the pairing, on every arrival order of frames and glove
  messages a lockstep graph can produce (hypothesis), with resent duplicates,
  glove messages for other frames, a reset and a restarted sim.
* The real teleop node process: a frame whose glove message comes after it,
  with a newer glove message for another frame already there, is answered
  only with its own glove angles; a glove message that came before its
  frame is kept for it.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from adroit_msgs_py.layout import N_JOINTS
from adroit_msgs_py.stamps import NS_PER_S
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_policy_node.teleop import GloveForFrame
from adroit_sim_node.joint_servo import JointServo
from hypothesis import given, settings
from hypothesis import strategies as st
from rosgraph import wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from adroit_msgs_py import names, qos, sensors

PERIOD_NS = round(CONTROL_PERIOD_S * NS_PER_S)


def stamp(k: int) -> int:
    return 1_000_000_000 + k * PERIOD_NS


def glove(k: int) -> np.ndarray:
    return np.full(N_JOINTS, 0.01 * k)


# --- the pairing --------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.booleans()), min_size=1, max_size=25))
def test_every_frame_is_answered_once_with_its_own_glove(orders):
    """Lockstep: frame k+1 exists only once frame k is answered; each glove message may come
    before or after its frame, a decoy for the next frame may come first, and a resend of the
    previous glove message may come late."""
    pairing = GloveForFrame()
    answers = []
    for k, (glove_first, decoy_next, resend_previous) in enumerate(orders):
        if decoy_next:
            answers.append(pairing.add_glove(stamp(k + 1), glove(k + 1)))
        if resend_previous and k > 0:
            answers.append(pairing.add_glove(stamp(k - 1), glove(k - 1)))
        if glove_first:
            answers += [pairing.add_glove(stamp(k), glove(k)), pairing.add_frame(stamp(k), f"frame {k}")]
        else:
            answers += [pairing.add_frame(stamp(k), f"frame {k}"), pairing.add_glove(stamp(k), glove(k))]
    answered = [a for a in answers if a is not None]
    assert [frame for frame, _ in answered] == [f"frame {k}" for k in range(len(orders))]
    for k, (_, q) in enumerate(answered):
        np.testing.assert_array_equal(q, glove(k))
    assert pairing.waiting_ns is None and pairing.superseded == 0


def test_a_frame_waits_for_its_glove_whatever_newer_glove_is_there():
    pairing = GloveForFrame()
    assert pairing.add_glove(stamp(0) - 7, glove(9)) is None  # a glove stamped at no frame (wall time)
    assert pairing.add_glove(stamp(1), glove(1)) is None      # the next frame's, already there
    assert pairing.add_frame(stamp(0), "frame 0") is None     # no glove message of its own yet
    assert pairing.waiting_ns == stamp(0)
    frame, q = pairing.add_glove(stamp(0), glove(0))
    assert frame == "frame 0"
    np.testing.assert_array_equal(q, glove(0))
    assert pairing.add_glove(stamp(0), glove(0)) is None      # the resent duplicate: ignored
    frame, q = pairing.add_frame(stamp(1), "frame 1")          # kept from before
    np.testing.assert_array_equal(q, glove(1))


def test_a_newer_frame_replaces_one_still_waiting():
    """A reset while frame 3 waits: frame 3 is never answered, or the sim would advance twice."""
    pairing = GloveForFrame()
    assert pairing.add_frame(stamp(3), "frame 3") is None
    assert pairing.add_frame(stamp(4), "reset frame") is None
    assert pairing.superseded == 1
    assert pairing.add_glove(stamp(3), glove(3)) is None
    frame, _ = pairing.add_glove(stamp(4), glove(4))
    assert frame == "reset frame"


def test_a_restarted_sim_drops_glove_messages_of_the_old_run():
    pairing = GloveForFrame()
    pairing.add_glove(stamp(5), glove(5))
    assert pairing.add_frame(stamp(4), "frame 4") is None
    assert pairing.add_glove(stamp(4), glove(4)) is not None
    # The sim started again at t = 0: frame 0's stamp is before the last answered one.
    assert pairing.add_frame(stamp(0), "new frame 0") is None
    assert pairing.add_frame(stamp(5), "new frame 5") is None  # the old run's glove of 5 is gone
    assert pairing.add_glove(stamp(5), glove(50))[0] == "new frame 5"


def test_glove_messages_kept_for_frames_not_seen_are_bounded():
    pairing = GloveForFrame(capacity=3)
    for k in range(1, 6):
        pairing.add_glove(stamp(k), glove(k))
    assert pairing.newest_glove_ns == stamp(5)
    assert pairing.add_frame(stamp(2), "frame 2") is None  # one of the oldest, dropped
    assert pairing.add_frame(stamp(3), "frame 3") is not None


# --- the node ---------------------------------------------------------------------------------


@pytest.mark.graph
@pytest.mark.timeout(120)
def test_lockstep_teleop_node_answers_a_frame_only_with_its_glove_message(launch, ros_node):
    from adroit_sim_node.model import tendon_jacobian

    teleop = launch("adroit_policy_node", "teleop", params={names.PARAM_TIMING: names.TIMING_LOCKSTEP})
    node = ros_node.node
    commands = ros_node.collect(Float64MultiArray, names.VALVE_COMMANDS, qos.LOCKSTEP)
    frames = node.create_publisher(JointState, names.JOINT_STATES, qos.LOCKSTEP)
    gloves = node.create_publisher(JointState, names.GLOVE_JOINT_STATES, qos.COMMAND)
    assert wait_for(lambda: frames.get_subscription_count() > 0 and gloves.get_subscription_count() > 0
                    and node.count_publishers(names.VALVE_COMMANDS) > 0, 60), teleop.log()
    time.sleep(1.0)  # let the teleop's side of the matching finish too

    rng = np.random.default_rng(0)
    q = rng.uniform(-0.3, 0.3, (2, N_JOINTS))
    qdot = rng.normal(size=(2, N_JOINTS))
    gloves.publish(sensors.GLOVE.to_msg(stamp(1), position=glove(1)))  # for frame 1, before it
    frames.publish(sensors.JOINTS.to_msg(stamp(0), position=q[0], velocity=qdot[0], effort=np.zeros(N_JOINTS)))
    # Frame 0 has no glove message yet; the newest one the node holds is frame 1's. Give a
    # newest-glove teleop the time to answer (wrongly), then send frame 0's glove message.
    wait_for(lambda: len(commands) > 0, 2.0)
    gloves.publish(sensors.GLOVE.to_msg(stamp(0), position=glove(0)))
    assert wait_for(lambda: len(commands) >= 1, 30), teleop.log()
    frames.publish(sensors.JOINTS.to_msg(stamp(1), position=q[1], velocity=qdot[1], effort=np.zeros(N_JOINTS)))
    gloves.publish(sensors.GLOVE.to_msg(stamp(0), position=glove(7)))  # a resend after the answer
    assert wait_for(lambda: len(commands) >= 2, 30), teleop.log()

    mapping = JointServo(tendon_jacobian())
    expected = [mapping.command(q[k], glove(k), qdot[k]) for k in range(2)]
    np.testing.assert_array_equal(sensors.valves_from_msg(commands[0]), expected[0])
    np.testing.assert_array_equal(sensors.valves_from_msg(commands[1]), expected[1])
    wait_for(lambda: len(commands) > 2, 1.0)
    assert len(commands) == 2  # one answer per frame
