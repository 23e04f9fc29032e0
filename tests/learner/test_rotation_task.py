"""The rotation task's own settings: its shipped learner configuration, start pose, targets, objects and cost."""

import numpy as np
import pytest

from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.sample_source import EpisodeRequest
from adroit_learner_node.tasks import make_task, task_config
from adroit_learner_node.tasks.rotation import (ROTATION_ANGLE_RAD, ROTATION_START_POSE, VARIANTS as ROTATION_VARIANTS,
                                                hand_axes, rotation_targets)
from adroit_msgs_py import geometry
from adroit_sim_node.scenes import OBJECTS, hand_pose
from adroit_learner_node.algorithm.iteration import TrajectoryLearner


def test_rotation_loads_its_shipped_configuration_and_other_tasks_the_defaults():
    rotation = task_config("rotation")
    assert rotation.init_policy.variance < LearnerConfig().init_policy.variance
    assert rotation.prior.kind == "gaussian"
    assert task_config("positioning") == LearnerConfig()


def test_every_variant_starts_in_the_hook_and_holds_that_pose_on_any_object():
    from adroit_sim_node.scenes import HAND_POSES

    for variant in ROTATION_VARIANTS:
        for obj in OBJECTS:
            task = make_task("rotation", variant, object=obj)
            assert task.sim.hand_pose == ROTATION_START_POSE == "hook" and task.sim.object == obj
            q_star = hand_pose(**HAND_POSES[ROTATION_START_POSE])
            x = np.zeros((task.horizon + 1, task.layout.dim))
            x[:, task.layout.slice("q")] = q_star
            u = np.zeros((1, task.horizon, 40))
            assert np.all(task.cost.term_totals(x[None], u)["joint"] == 0.0)  # q* is the start pose
            x[:, task.layout.slice("q")] = hand_pose(**HAND_POSES["cup"])
            assert np.all(task.cost.term_totals(x[None], u)["joint"] > 0.0)
    with pytest.raises(ValueError, match="object"):
        make_task("rotation", "cw", object="teapot")


def test_targets_turn_the_start_by_the_angle_about_the_hands_axes_clockwise_negative():
    vertical, horizontal = hand_axes()
    assert vertical @ horizontal == pytest.approx(0.0, abs=1e-12)
    assert vertical[2] > 0.7  # out of the palm, upwards: 40 degrees from the world's vertical
    start = np.array([1.0, 0.0, 0.0])  # the object at heading 0 lies along world x
    for variant in ROTATION_VARIANTS:
        targets = rotation_targets(variant, 10)
        axis = geometry.tube_axis(targets[-1])
        turn = np.degrees(np.arccos(axis @ start))
        if variant == "cw-ccw":
            assert np.allclose(targets[-1], 0.0) and turn == pytest.approx(0.0, abs=1e-6)
            axis = geometry.tube_axis(targets[5])
            turn = np.degrees(np.arccos(axis @ start))
        assert turn == pytest.approx(np.degrees(ROTATION_ANGLE_RAD)), variant
        about = horizontal if variant.startswith("horizontal") else vertical
        sense = np.cross(start, axis) @ about  # > 0: anticlockwise seen from the axis's tip
        clockwise_first = variant.split("-")[0] == "cw" or variant == "horizontal-cw"
        assert (sense < 0) == clockwise_first, variant


def test_rotations_about_the_vertical_hold_the_wrist_flexion_closed_and_the_policy_obeys():
    """The learner's policy for cw has mean 0 and no noise on WRJ0's valves; other valves explore."""
    from adroit_learner_node.run import close_valves
    from adroit_msgs_py.layout import CYLINDER_NAMES, WRIST_CYLINDERS, WRIST_FLEXION_CYLINDERS

    expected = {"cw": WRIST_FLEXION_CYLINDERS, "ccw": WRIST_FLEXION_CYLINDERS, "cw-ccw": WRIST_FLEXION_CYLINDERS,
                "cw-no-wrist": WRIST_CYLINDERS, "horizontal-cw": (), "horizontal-ccw": ()}
    for variant, closed in expected.items():
        assert make_task("rotation", variant).closed_valves == closed
        # cw-no-wrist also locks both wrist joints in the model (the paper's locked wrist).
        locked = make_task("rotation", variant).sim.driver_config().locked_joints
        assert locked == (("WRJ1", "WRJ0") if variant == "cw-no-wrist" else ()), variant
    task = make_task("rotation", "cw", horizon=5)
    learner = TrajectoryLearner(task_config("rotation"), task.cost, task.horizon, task.layout.dim, 40)
    policy = close_valves(learner.policy(), task.closed_valves)
    idx = [CYLINDER_NAMES.index(c) for c in WRIST_FLEXION_CYLINDERS]
    free = [i for i in range(40) if i not in idx]
    assert np.all(policy.k[:, idx] == 0) and np.all(policy.K[:, idx] == 0) and np.all(policy.chol[:, idx] == 0)
    assert np.all(np.abs(policy.chol[:, free, free]) > 0)


def test_the_mean_zero_first_controller_keeps_the_tube_in_the_hand():
    """Iteration 0's controller without its noise holds the valves closed: the tube stays put."""
    task = make_task("rotation", "cw", horizon=40)
    assert abs(ROTATION_ANGLE_RAD) >= np.radians(45)
    learner = TrajectoryLearner(task_config("rotation"), task.cost, task.horizon, task.layout.dim, 40)
    source = InProcessSampleSource(task.sim, task.layout)
    sample = source.run(learner.policy(), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    source.close()
    figures = task.figures(sample.states[None])
    assert figures["dropped"] == 0
    pos = sample.states[:, task.layout.slice("obj_pos")]
    assert np.abs(pos - pos[0]).max() < 0.01


def test_fingers_in_contact_counts_each_finger_once_and_wrist_travel_is_the_largest_excursion():
    from adroit_learner_node.tasks.rotation import CONTACT_FORCE_N, fingers_in_contact, wrist_travel
    from adroit_msgs_py.layout import HAND_OBJECT, JOINT_NAMES, N_TOUCH, TOUCH_SITE_NAMES

    touch = np.zeros((4, N_TOUCH))
    touch[1, TOUCH_SITE_NAMES.index("Tch_fftip")] = 2 * CONTACT_FORCE_N
    touch[2, TOUCH_SITE_NAMES.index("Tch_ffmiddle")] = 2 * CONTACT_FORCE_N  # the same finger again
    touch[3, TOUCH_SITE_NAMES.index("Tch_thproximal")] = 2 * CONTACT_FORCE_N
    touch[:, TOUCH_SITE_NAMES.index("Tch_palm")] = 10.0  # the palm is not a finger
    touch[:, TOUCH_SITE_NAMES.index("Tch_lftip")] = 0.5 * CONTACT_FORCE_N  # below the threshold
    assert fingers_in_contact(touch) == 2
    with pytest.raises(ValueError, match="touch"):
        fingers_in_contact(touch[:, :5])
    states = np.zeros((3, HAND_OBJECT.dim))
    q = HAND_OBJECT.slice("q")
    states[:, q.start + JOINT_NAMES.index("WRJ1")] = [0.1, 0.13, 0.08]
    states[:, q.start + JOINT_NAMES.index("FFJ2")] = [0.0, 1.0, 0.0]  # a finger is not the wrist
    assert wrist_travel(states, HAND_OBJECT) == pytest.approx(0.03)
