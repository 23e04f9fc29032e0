"""The MuJoCo model: scenes compile and step cleanly; names, limits and tendons agree with the contract."""

from dataclasses import fields

import numpy as np
import pytest

from adroit_msgs_py import names
from adroit_msgs_py.layout import COUPLED_JOINTS, CYLINDER_PAIRS, CYLINDER_NAMES, JOINT_LIMITS, JOINT_NAMES
from adroit_msgs_py.timing import PHYSICS_STEP_S, STEPS_PER_PERIOD
from adroit_sim_node import model, scenes
from adroit_sim_node.driver import DriverConfig
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mujoco_driver import MujocoDriver
from adroit_sim_node.pneumatics import PNEUMATICS_CHAMBER, PNEUMATICS_MODELS, PneumaticsConfig

SCENE_CASES = [(scenes.POSITIONING, scenes.GRAVITY_AGAINST, scenes.DEFAULT_OBJECT),
               (scenes.POSITIONING, scenes.GRAVITY_ASSISTED, scenes.DEFAULT_OBJECT)] + [
    (scene, scenes.GRAVITY_AGAINST, obj) for scene in (scenes.ROTATION, scenes.PICKUP) for obj in scenes.OBJECTS]


@pytest.mark.parametrize("scene,gravity,obj", SCENE_CASES)
def test_scene_steps_2s_under_random_valves_without_warning(scene, gravity, obj):
    driver = MujocoDriver()
    driver.configure(DriverConfig(scene=scenes.scene_config(scene, gravity, obj)))
    driver.activate()
    rng = np.random.default_rng(1)
    for _ in range(40):  # 40 control periods of 50 ms
        driver.write(rng.uniform(-1, 1, 40))
        driver.step(STEPS_PER_PERIOD)  # raises SimulationUnstable on any warning
    assert [w.number for w in driver.data.warning] == [0] * len(driver.data.warning)
    reading = driver.read()
    assert np.isfinite(reading.q).all() and reading.has_object == (scene != scenes.POSITIONING)
    if reading.has_object:  # a marker at each end of this object
        spec = scenes.OBJECTS[obj]
        assert np.linalg.norm(reading.markers[0] - reading.markers[1]) == pytest.approx(spec.length_m, abs=1e-3)
        assert driver.hand.model.body(model.TUBE_BODY).mass[0] == pytest.approx(spec.mass_kg)


def test_the_objects_differ_as_table_2s_do_and_the_positioning_scene_takes_none():
    tube = scenes.OBJECTS[scenes.DEFAULT_OBJECT]
    assert list(scenes.OBJECTS)[0] == scenes.DEFAULT_OBJECT == "tube" and len(scenes.OBJECTS) == 4
    rod, thick, bar = (scenes.OBJECTS[n] for n in ("rod", "thick-cylinder", "bar"))
    assert rod.length_m < tube.length_m and rod.mass_kg < tube.mass_kg
    assert thick.half_width_m > tube.half_width_m and bar.shape == scenes.BOX
    with pytest.raises(ValueError, match="object: expected one of"):
        scenes.scene_config(scenes.ROTATION, object_name="teapot")
    with pytest.raises(ValueError, match="has no object"):
        scenes.scene_config(scenes.POSITIONING, object_name="rod")


@pytest.mark.parametrize("law", PNEUMATICS_MODELS)
def test_model_has_the_contract_structure(law):
    hand = model.compile_hand(scenes.scene_config(scenes.ROTATION), PneumaticsConfig(model=law))
    m = hand.model
    assert m.opt.timestep == PHYSICS_STEP_S == 0.002
    assert STEPS_PER_PERIOD == 25
    assert m.nu == 40 and m.ntendon == 44 and m.nsensor == 21
    for j in JOINT_NAMES:
        assert tuple(np.round(m.joint(j).range, 3)) == JOINT_LIMITS[j]
    for c in CYLINDER_NAMES:  # pull-only: force in [0, rated], shortening the tendon
        act = m.actuator(c)
        assert act.gear[0] == -1 and act.trnid[0] == m.tendon("T_" + c).id
        if law == PNEUMATICS_CHAMBER:  # the control is a target pressure; the force is limited
            assert not act.ctrllimited and act.forcelimited and act.forcerange[0] == 0
        else:  # the control is the force itself
            assert act.ctrllimited and act.ctrlrange[0] == 0
    assert m.body(model.HAND_ROOT_BODY).parentid == m.body(model.MOUNT_BODY).id
    assert m.body(model.MOUNT_BODY).parentid == 0  # fixed base: no joint above the wrist
    assert m.opt.noslip_iterations == 0


def test_tendon_jacobian_rows_columns_and_pair_convention():
    jac = model.tendon_jacobian()
    assert jac.shape == (40, 24)
    for a, b in CYLINDER_PAIRS:
        ia, ib = CYLINDER_NAMES.index(a), CYLINDER_NAMES.index(b)
        np.testing.assert_array_equal(jac[ia], -jac[ib])  # antagonists
        assert jac[ia].max() > 0  # the first of a pair has the positive coefficient
    assert jac[CYLINDER_NAMES.index("FFJ2u"), JOINT_NAMES.index("FFJ2")] == pytest.approx(0.01)


def test_coupling_tendons_give_the_dip_pip_ratio():
    hand = model.compile_hand(scenes.scene_config(scenes.POSITIONING), PneumaticsConfig())
    for row, (dip, pip) in zip(hand.coupling_jacobian, COUPLED_JOINTS.items()):
        ratio = -row[JOINT_NAMES.index(pip)] / row[JOINT_NAMES.index(dip)]
        assert ratio == pytest.approx(scenes.DIP_PIP_RATIO)


def test_named_poses_are_within_limits():
    limits = scenes.joint_limits_array()
    for name in scenes.HAND_POSES:
        q = scenes.pose_vector(name)
        assert np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1]), name


def test_noise_parameter_groups_match_noise_config():
    assert tuple(f.name for f in fields(NoiseConfig)) == names.PARAM_NOISE_GROUPS


def test_unknown_scene_and_fixed_orientation_are_refused():
    with pytest.raises(ValueError, match="scene"):
        scenes.scene_config("juggling")
    with pytest.raises(ValueError, match="fixed orientation"):
        scenes.scene_config(scenes.ROTATION, scenes.GRAVITY_ASSISTED)
