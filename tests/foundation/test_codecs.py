"""Every codec of the contract round-trips and refuses malformed input with a message naming the field."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from adroit_msgs_py import bundle, sensors
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.state import assemble_state
from adroit_msgs_py.payloads import LinearGaussianPolicy, Sample

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
stamps = st.integers(min_value=0, max_value=2**62)


def vectors(n):
    return hnp.arrays(np.float64, n, elements=finite)


@pytest.mark.parametrize("group", [sensors.JOINTS, sensors.CYLINDERS, sensors.TACTILE, sensors.GLOVE])
@settings(max_examples=25, deadline=None)
@given(data=st.data(), stamp=stamps)
def test_joint_groups_round_trip(group, data, stamp):
    values = {f: data.draw(vectors(len(group.names))) for f in group.fields}
    reading = group.from_msg(group.to_msg(stamp, **values))
    assert reading.stamp_ns == stamp
    for field in sensors.JOINT_FIELDS:
        got = getattr(reading, field)
        if field in group.fields:
            np.testing.assert_array_equal(got, values[field])
        else:
            assert got is None


@pytest.mark.parametrize("group", [sensors.JOINTS, sensors.CYLINDERS, sensors.TACTILE, sensors.GLOVE])
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_joint_groups_match_values_by_name_in_any_order(group, data):
    values = {f: data.draw(vectors(len(group.names))) for f in group.fields}
    msg = group.to_msg(7, **values)
    perm = np.array(data.draw(st.permutations(range(len(group.names)))))
    msg.name = [group.names[i] for i in perm]
    for field in group.fields:
        setattr(msg, field, values[field][perm].tolist())
    reading = group.from_msg(msg)
    for field in group.fields:
        np.testing.assert_array_equal(getattr(reading, field), values[field])  # back in the group's order
    assert group.from_msg(msg).stamp_ns == 7  # the cached permutation gives the same


def test_joint_group_refuses_missing_unknown_and_repeated_names_naming_them():
    base = sensors.JOINTS.to_msg(1, position=np.zeros(24), velocity=np.zeros(24), effort=None)
    cases = {
        "missing ['WRJ1']; unknown ['XXJ9']": ["XXJ9", *base.name[1:]],
        "missing ['WRJ1']; repeated ['WRJ0']": ["WRJ0", *base.name[1:]],
        "expected 24 names, got 25 (any order, each once): unknown ['extra']": [*base.name, "extra"],
        "expected 24 names, got 23 (any order, each once): missing ['THJ0']": base.name[:-1],
    }
    for message, names_ in cases.items():
        msg = sensors.JOINTS.to_msg(1, position=np.zeros(24), velocity=np.zeros(24), effort=None)
        msg.name = list(reversed(names_)) if len(names_) == 24 else names_
        with pytest.raises(ValueError) as err:
            sensors.JOINTS.from_msg(msg)
        assert str(err.value).startswith("joint_states.name: ") and message in str(err.value), str(err.value)


def test_joint_group_refuses_mismatched_names_sizes_and_nan():
    msg = sensors.JOINTS.to_msg(1, position=np.zeros(24), velocity=np.zeros(24), effort=np.zeros(24))
    msg.name = list(reversed(msg.name))[:3]
    with pytest.raises(ValueError, match="expected 24 names, got 3"):
        sensors.JOINTS.from_msg(msg)
    msg = sensors.CYLINDERS.to_msg(1, position=np.zeros(40), velocity=np.zeros(40), effort=np.zeros(40))
    msg.velocity = [0.0] * 39
    with pytest.raises(ValueError, match="cylinder_states.velocity: expected 40 values, got 39"):
        sensors.CYLINDERS.from_msg(msg)
    msg.velocity = [0.0] * 39 + [float("inf")]
    with pytest.raises(ValueError, match="cylinder_states.velocity: non-finite value inf at index 39"):
        sensors.CYLINDERS.from_msg(msg)
    tactile = sensors.TACTILE.to_msg(1, effort=np.zeros(21))
    tactile.position = [0.0] * 21
    with pytest.raises(ValueError, match="tactile_states.position: expected empty"):
        sensors.TACTILE.from_msg(tactile)
    with pytest.raises(ValueError, match="expected fields"):
        sensors.TACTILE.to_msg(1, position=np.zeros(21))


@settings(max_examples=25, deadline=None)
@given(stamp=stamps, pts=vectors(6), pos=vectors(3), lin=vectors(3), ang=vectors(3),
       quat=hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_mocap_codecs_round_trip(stamp, pts, pos, lin, ang, quat):
    got_stamp, got_pts = sensors.markers_from_msg(sensors.markers_to_msg(stamp, pts.reshape(2, 3)))
    assert got_stamp == stamp
    np.testing.assert_array_equal(got_pts, pts.reshape(2, 3))
    unit = quat / np.linalg.norm(quat)
    got_stamp, got_pos, got_quat = sensors.pose_from_msg(sensors.pose_to_msg(stamp, pos, unit))
    np.testing.assert_array_equal(got_pos, pos)
    np.testing.assert_array_equal(got_quat, unit)  # as sent: its one normalization is the state's
    _, got_lin, got_ang = sensors.twist_from_msg(sensors.twist_to_msg(stamp, lin, ang))
    np.testing.assert_array_equal(got_lin, lin)
    np.testing.assert_array_equal(got_ang, ang)


@settings(max_examples=200, deadline=None)
@given(quat=hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_state_from_a_decoded_pose_equals_the_state_from_the_reading(quat):
    # A driver's quaternion is unit only to rounding. The controller builds its state from the
    # decoded message, the in-process source from the reading itself: the two must agree to the
    # last bit, or contact drives a graph run and its in-process twin apart.
    unit = quat / np.linalg.norm(quat)
    _, _, decoded = sensors.pose_from_msg(sensors.pose_to_msg(0, np.zeros(3), unit))
    zeros = np.zeros(24), np.zeros(24), np.zeros(40)
    def state(q):
        return assemble_state(HAND_OBJECT, *zeros, np.zeros(3), q, np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(state(decoded), state(unit))


def test_mocap_codecs_refuse_malformed_input():
    msg = sensors.markers_to_msg(0, np.zeros((2, 3)))
    msg.poses = msg.poses[:1]
    with pytest.raises(ValueError, match="expected 2 markers, got 1"):
        sensors.markers_from_msg(msg)
    pose = sensors.pose_to_msg(0, np.zeros(3), [1.0, 0, 0, 0])
    pose.pose.orientation.w = 2.0
    with pytest.raises(ValueError, match="unit quaternion"):
        sensors.pose_from_msg(pose)
    pose.header.frame_id = "map"
    with pytest.raises(ValueError, match="frame_id: expected 'world', got 'map'"):
        sensors.pose_from_msg(pose)
    twist = sensors.twist_to_msg(0, np.zeros(3), np.zeros(3))
    twist.twist.angular.z = float("nan")
    with pytest.raises(ValueError, match="object_twist.angular: non-finite"):
        sensors.twist_from_msg(twist)


@settings(max_examples=25, deadline=None)
@given(u=vectors(40))
def test_valve_commands_round_trip(u):
    np.testing.assert_array_equal(sensors.valves_from_msg(sensors.valves_to_msg(u)), u)


def test_valve_commands_refuse_wrong_length_and_non_finite():
    msg = sensors.valves_to_msg(np.zeros(40))
    msg.data = [0.0] * 39
    msg.layout.dim = []
    with pytest.raises(ValueError, match="valve_commands.data: expected 40 values, got 39"):
        sensors.valves_from_msg(msg)
    msg.data = [0.0] * 39 + [float("nan")]
    with pytest.raises(ValueError, match="non-finite value nan at index 39"):
        sensors.valves_from_msg(msg)
    msg = sensors.valves_to_msg(np.zeros(40))
    msg.layout.dim[0].label = "pressures"
    with pytest.raises(ValueError, match="expected dim 'valves'"):
        sensors.valves_from_msg(msg)


def policies(max_t=6, max_du=4, max_dx=5):
    @st.composite
    def build(draw):
        T, du, dx = (draw(st.integers(1, m)) for m in (max_t, max_du, max_dx))
        K = draw(hnp.arrays(np.float64, (T, du, dx), elements=finite))
        k = draw(hnp.arrays(np.float64, (T, du), elements=finite))
        chol = np.tril(draw(hnp.arrays(np.float64, (T, du, du), elements=st.floats(0, 10))))
        nominal = draw(st.booleans())
        x_nom = draw(hnp.arrays(np.float64, (T, dx), elements=finite)) if nominal else None
        u_nom = draw(hnp.arrays(np.float64, (T, du), elements=finite)) if nominal else None
        dt = draw(st.floats(1e-3, 1.0))
        version = draw(st.integers(0, 2**40))
        return LinearGaussianPolicy(K=K, k=k, chol=chol, dt=dt, x_nominal=x_nom, u_nominal=u_nom,
                                    version=version)
    return build()


@settings(max_examples=40, deadline=None)
@given(policy=policies())
def test_linear_gaussian_policy_round_trips(policy):
    got = LinearGaussianPolicy.from_msg(policy.to_msg())
    for field in ("K", "k", "chol", "x_nominal", "u_nominal"):
        np.testing.assert_array_equal(getattr(got, field), getattr(policy, field))
    assert (got.dt, got.version) == (policy.dt, policy.version)


def test_minimal_policy_executes_u_equals_Kx_plus_k():
    rng = np.random.default_rng(1)
    K, k = rng.normal(size=(3, 2, 4)), rng.normal(size=(3, 2))
    policy = LinearGaussianPolicy(K=K, k=k, chol=np.tile(np.eye(2), (3, 1, 1)), dt=0.05)
    x = rng.normal(size=4)
    np.testing.assert_allclose(policy.mean_action(1, x), K[1] @ x + k[1])
    assert policy.version == 0 and policy.horizon == 3
    np.testing.assert_array_equal(policy.covariance(), np.tile(np.eye(2), (3, 1, 1)))


def _policy_args(T=3, du=2, dx=4):
    return dict(K=np.zeros((T, du, dx)), k=np.zeros((T, du)), chol=np.tile(np.eye(du), (T, 1, 1)), dt=0.05)


@pytest.mark.parametrize("change, message", [
    (dict(k=np.zeros((3, 3))), r"k: expected shape \(3, 2\), got \(3, 3\)"),
    (dict(chol=np.zeros((2, 2, 2))), r"chol: expected shape \(3, 2, 2\)"),
    (dict(chol=np.tile(np.ones((2, 2)), (3, 1, 1))), "lower-triangular"),
    (dict(K=np.full((3, 2, 4), np.nan)), "K: non-finite"),
    (dict(x_nominal=np.zeros((3, 5))), r"x_nominal: expected shape \(3, 4\)"),
    (dict(dt=0.0), "dt: expected a positive period"),
    (dict(K=np.zeros((2, 4))), "K: expected 3 dimensions"),
])
def test_linear_gaussian_policy_refuses_bad_fields(change, message):
    with pytest.raises(ValueError, match=message):
        LinearGaussianPolicy(**{**_policy_args(), **change})


def test_policy_decoder_refuses_malformed_messages():
    msg = LinearGaussianPolicy(**_policy_args()).to_msg()
    msg.layout.dim[0].label = "schema=Sample/1"
    with pytest.raises(ValueError, match="schema: expected 'schema=LinearGaussianPolicy/1'"):
        LinearGaussianPolicy.from_msg(msg)
    msg = LinearGaussianPolicy(**_policy_args()).to_msg()
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match="within"):
        LinearGaussianPolicy.from_msg(msg)
    msg = LinearGaussianPolicy(**_policy_args()).to_msg()
    msg.data[0] = float("nan")
    with pytest.raises(ValueError, match="LinearGaussianPolicy/1.K: non-finite"):
        LinearGaussianPolicy.from_msg(msg)
    msg = LinearGaussianPolicy(**_policy_args()).to_msg()
    msg.layout.dim = [d for d in msg.layout.dim if not d.label.startswith("chol")]
    with pytest.raises(ValueError):
        LinearGaussianPolicy.from_msg(msg)


def samples():
    @st.composite
    def build(draw):
        T, dx, du = draw(st.integers(1, 8)), draw(st.integers(1, 6)), draw(st.integers(1, 4))
        obs = {name: draw(hnp.arrays(np.float64, (T + 1, draw(st.integers(1, 5))), elements=finite))
               for name in draw(st.sets(st.sampled_from(["tactile", "joint_effort"])))}
        return Sample(
            states=draw(hnp.arrays(np.float64, (T + 1, dx), elements=finite)),
            actions=draw(hnp.arrays(np.float64, (T, du), elements=finite)),
            stamps=np.cumsum(draw(hnp.arrays(np.float64, T + 1, elements=st.floats(0, 1)))),
            sample_id=draw(st.from_regex(r"[a-z0-9_-]{1,12}", fullmatch=True)),
            observations=obs,
            meta=draw(st.dictionaries(st.from_regex(r"[a-z_]{1,8}", fullmatch=True),
                                      st.from_regex(r"[ -~]{0,12}", fullmatch=True), max_size=3)),
        )
    return build()


@settings(max_examples=40, deadline=None)
@given(sample=samples())
def test_sample_round_trips(sample):
    got = Sample.from_msg(sample.to_msg())
    np.testing.assert_array_equal(got.states, sample.states)
    np.testing.assert_array_equal(got.actions, sample.actions)
    np.testing.assert_array_equal(got.stamps, sample.stamps)
    assert got.sample_id == sample.sample_id and dict(got.meta) == dict(sample.meta)
    assert set(got.observations) == set(sample.observations)
    for key, value in sample.observations.items():
        np.testing.assert_array_equal(got.observations[key], value)


@pytest.mark.parametrize("change, message", [
    (dict(states=np.zeros((3, 2))), r"states: expected 5 rows \(T\+1\), got 3"),
    (dict(stamps=np.zeros(4)), r"stamps: expected shape \(5,\)"),
    (dict(stamps=np.array([0.0, 1, 2, 1, 3])), "non-decreasing"),
    (dict(observations={"tactile": np.zeros((4, 21))}), r"observations\['tactile'\]: expected 5 rows"),
    (dict(actions=np.full((4, 2), np.inf)), "actions: non-finite"),
    (dict(sample_id=""), "sample_id"),
])
def test_sample_refuses_bad_fields(change, message):
    args = dict(states=np.zeros((5, 3)), actions=np.zeros((4, 2)), stamps=np.arange(5.0), sample_id="s")
    with pytest.raises(ValueError, match=message):
        Sample(**{**args, **change})


def test_bundle_refuses_oversize_and_inconsistent_layouts(monkeypatch):
    monkeypatch.setattr(bundle, "MAX_ELEMENTS", 10)
    with pytest.raises(ValueError, match="exceeds the cap of 10"):
        bundle.encode("X/1", {"a": np.zeros(11)}, {})
    monkeypatch.undo()
    msg = bundle.encode("X/1", {"a": np.zeros((2, 3)), "b": np.ones(2)}, {"k": "v"})
    arrays, meta = bundle.decode(msg, "X/1")
    assert arrays["a"].shape == (2, 3) and meta == {"k": "v"}
    msg.layout.dim[2].label = "a:4x2"
    with pytest.raises(ValueError, match=r"X/1.a: shape \(4, 2\) does not match size 6"):
        bundle.decode(msg, "X/1")
    msg = bundle.encode("X/1", {"a": np.zeros(3)}, {})
    msg.data = list(msg.data) + [0.0]
    with pytest.raises(ValueError, match="X/1.data: expected 3 values, got 4"):
        bundle.decode(msg, "X/1")
    monkeypatch.setattr(bundle, "MAX_ELEMENTS", 3)
    with pytest.raises(ValueError, match="exceeds the cap of 3"):
        bundle.decode(msg, "X/1")
    with pytest.raises(ValueError, match="unknown field"):
        bundle.require({"a": 1, "zz": 2}, "X/1", ("a",))
