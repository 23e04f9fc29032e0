"""The state/action layouts name every slice and cover the vector exactly once."""

import numpy as np
import pytest

from adroit_msgs_py import layout
from adroit_msgs_py.state import assemble_state
from adroit_msgs_py.geometry import cross3, quat_to_rotvec, rotvec_to_quat, quat_from_x_axis, yaw_of_x_axis


def test_names_and_sizes_of_the_hand():
    assert layout.N_JOINTS == 24 and len(set(layout.JOINT_NAMES)) == 24
    assert layout.N_CYLINDERS == 40 and len(set(layout.CYLINDER_NAMES)) == 40
    assert len(layout.ACTUATED_JOINTS) == 20
    assert layout.N_TOUCH == 21 and all(n.startswith("Tch_") for n in layout.TOUCH_SITE_NAMES)
    assert set(layout.JOINT_LIMITS) == set(layout.JOINT_NAMES)
    # Each antagonistic pair actuates the joint whose name it starts with.
    for joint, (agonist, antagonist) in zip(layout.ACTUATED_JOINTS, layout.CYLINDER_PAIRS):
        assert agonist[:4] == antagonist[:4] == joint


@pytest.mark.parametrize("lay, dim", [(layout.HAND, 88), (layout.HAND_OBJECT, 100)])
def test_layout_slices_partition_the_state(lay, dim):
    assert lay.dim == dim == len(lay.names())
    covered = np.zeros(dim, dtype=int)
    for seg, _ in lay.segments:
        covered[lay.slice(seg)] += 1
    assert np.all(covered == 1)
    assert lay.names()[lay.joint_index("FFJ3")] == "q/FFJ3"
    assert lay.names()[lay.joint_index("THJ0", "qdot")] == "qdot/THJ0"


def test_unknown_segment_and_layout_are_named_in_the_error():
    with pytest.raises(KeyError, match="obj_pos"):
        layout.HAND.slice("obj_pos")
    with pytest.raises(ValueError, match="unknown state layout 'arm'"):
        layout.layout_by_name("arm")


def test_assemble_state_places_each_reading_in_its_slice():
    q, qd, p = np.arange(24.0), -np.arange(24.0), np.full(40, 250.0)
    quat = rotvec_to_quat([0.0, 0.0, 0.5])
    x = assemble_state(layout.HAND_OBJECT, q, qd, p, [0.1, 0.2, 0.3], quat, [1, 2, 3], [4, 5, 6])
    lay = layout.HAND_OBJECT
    np.testing.assert_array_equal(x[lay.slice("q")], q)
    np.testing.assert_array_equal(x[lay.slice("qdot")], qd)
    np.testing.assert_allclose(x[lay.slice("pressure")], 2.5)
    np.testing.assert_allclose(x[lay.slice("obj_rot")], [0.0, 0.0, 0.5])
    with pytest.raises(ValueError, match="needs the object"):
        assemble_state(lay, q, qd, p)
    with pytest.raises(ValueError, match="qdot: non-finite"):
        assemble_state(layout.HAND, q, np.full(24, np.nan), p)


def test_rotation_helpers_agree():
    rng = np.random.default_rng(0)
    for _ in range(50):
        r = rng.normal(size=3)
        r *= rng.uniform(0, np.pi - 1e-3) / np.linalg.norm(r)
        np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), r, atol=1e-9)
    yaw = 0.7
    q = quat_from_x_axis([np.cos(yaw), np.sin(yaw), 0.0])
    assert yaw_of_x_axis(q) == pytest.approx(yaw)


def test_cross3_is_np_cross_bit_for_bit():
    """The sim's marker estimate uses cross3 for speed; its frames must not change by a bit."""
    rng = np.random.default_rng(3)
    cases = [(rng.normal(size=3) * 10.0 ** rng.uniform(-9, 9), rng.normal(size=3)) for _ in range(2000)]
    cases += [(np.array([1.0, 0.0, 0.0]), np.array([-0.0, -0.5, 0.25])), (np.zeros(3), -np.ones(3))]
    for a, b in cases:
        got, want = cross3(a, b), np.cross(a, b)
        assert got.tobytes() == want.tobytes(), (a, b)  # tobytes: equal signs of zero too
