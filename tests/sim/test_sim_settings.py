"""SimSettings: every sim parameter, typed; the ROS names map onto it and back; bad values are refused."""

import math
from dataclasses import replace

import numpy as np
import pytest

from adroit_msgs_py import names
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_sim_node import node_params, scenes
from adroit_sim_node.driver import DriverConfig
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mock_driver import MockDriver
from adroit_sim_node.pneumatics import PneumaticsConfig
from adroit_sim_node.settings import PARAMETERS, SimSettings, open_driver


def test_every_parameter_has_a_field_and_the_defaults_are_the_configs():
    assert len({p.name for p in PARAMETERS}) == len(PARAMETERS) == 28
    values = SimSettings().ros_parameters()
    assert list(values) == [p.name for p in PARAMETERS]
    assert values[names.PARAM_INITIAL_HEADING] == 0.0 and values[names.PARAM_DRIVER] == "mujoco"
    assert SimSettings().driver_config() == DriverConfig()
    assert SimSettings().initial_state(draw=2) == scenes.InitialState(draw=2)
    assert SimSettings().ros_parameters(changed_only=True) == {}


def test_parameters_map_onto_the_settings_and_back():
    values = {names.PARAM_SCENE: "pickup", names.PARAM_INITIAL_HEADING: math.radians(30.0),
              names.PARAM_INITIAL_SEED: 7, names.PARAM_SUPPLY_PRESSURE: 400.0,
              names.PARAM_NOISE_PREFIX + "touch_n": 0.0}
    settings = SimSettings.from_parameters(values)
    assert settings.scene == "pickup" and settings.heading_rad == math.radians(30.0) and settings.seed == 7
    assert settings.noise == replace(NoiseConfig(), touch_n=0.0)
    assert settings.ros_parameters(changed_only=True) == values
    assert SimSettings.from_parameters(settings.ros_parameters()) == settings
    config = settings.driver_config()
    assert config.scene == scenes.scene_config("pickup")
    assert config.pneumatics == PneumaticsConfig(supply_pressure_kpa=400.0)
    initial = settings.initial_state(draw=1)
    assert (initial.heading_rad, initial.seed, initial.draw) == (math.radians(30.0), 7, 1)


@pytest.mark.parametrize("change, field", [
    (dict(scene="kitchen"), "scene"),
    (dict(scene="rotation", gravity="assisted"), "gravity"),
    (dict(timing="fast"), "timing"),
    (dict(hand_pose="bogus"), "hand_pose"),
    (dict(heading_rad=4.0), "heading_rad"),
    (dict(heading_rad=float("nan")), "heading_rad"),
    (dict(noise_fraction=0.6), "noise_fraction"),
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(supply_pressure_kpa=5000.0), "supply_pressure_kpa"),
    (dict(time_constant_s="fast"), "time_constant_s"),
    (dict(pneumatics_model="adiabatic"), "pneumatics_model"),
    (dict(pneumatics_model=1), "pneumatics_model"),
    (dict(noise=NoiseConfig(touch_n=2.0)), "noise.touch_n"),
    (dict(driver=""), "driver"),
    (dict(locked_joints="WRJ0,elbow"), "locked_joints"),
    (dict(locked_joints="WRJ0,WRJ0"), "locked_joints"),
    (dict(scene="rotation", object="teapot"), "object"),
    (dict(object="rod"), "object"),  # the positioning scene has no object
])
def test_a_bad_value_is_refused_naming_its_field(change, field):
    with pytest.raises(ValueError, match=f"^{field}: "):
        SimSettings(**change)


def test_unknown_parameter_names_are_refused():
    with pytest.raises(ValueError, match="unknown sim parameters .'initial_state.object_yaw_rad'."):
        SimSettings.from_parameters({"initial_state.object_yaw_rad": 0.1})


def test_numbers_are_stored_as_floats():
    settings = SimSettings(heading_rad=1, supply_pressure_kpa=np.float64(400))
    assert type(settings.heading_rad) is float and type(settings.supply_pressure_kpa) is float
    assert type(SimSettings(seed=np.int64(3)).seed) is int


def test_the_node_declares_every_field_with_its_default_and_range():
    for spec in PARAMETERS:
        default = SimSettings().value(spec.name)
        desc = node_params.descriptor(spec, default)
        assert desc.name == spec.name and desc.read_only == spec.read_only
        ranges = list(desc.floating_point_range) + list(desc.integer_range)
        assert (spec.bounds is None) == (not ranges)
    node_params.check_one(names.PARAM_DRIVER, "mock")
    with pytest.raises(ValueError, match="unknown driver"):
        node_params.check_one(names.PARAM_DRIVER, "warp-drive")
    with pytest.raises(ValueError, match="unknown pose"):
        node_params.check_one(names.PARAM_INITIAL_POSE, "bogus")


def test_open_driver_gives_an_active_configured_driver():
    settings = SimSettings(driver="mock", scene="pickup", heading_rad=0.5)
    driver = open_driver(settings)
    assert isinstance(driver, MockDriver) and driver.active
    assert driver.config == settings.driver_config()
    driver.reset(settings.initial_state(draw=0))
    assert driver.read().state(HAND_OBJECT).shape == (HAND_OBJECT.dim,)
    driver.deactivate()
    with pytest.raises(ValueError, match="unknown driver"):
        open_driver(SimSettings(driver="warp-drive"))


def test_an_episode_request_sets_the_initial_state_and_in_process_sources_take_only_settings():
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.sample_source import EpisodeRequest
    from adroit_msgs_py.payloads import LinearGaussianPolicy

    task = SimSettings(scene="pickup", heading_rad=0.2)
    request = EpisodeRequest(noise_seed=1, init_seed=4, init_noise_fraction=0.05, heading_rad=-0.3)
    assert request.sim_settings(task) == replace(task, seed=4, noise_fraction=0.05, heading_rad=-0.3)
    assert EpisodeRequest(noise_seed=1).sim_settings(task).heading_rad == 0.2  # the task's own
    assert request.sim_parameters() == {names.PARAM_INITIAL_SEED: 4, names.PARAM_INITIAL_NOISE: 0.05,
                                        names.PARAM_INITIAL_HEADING: -0.3}
    rng = np.random.default_rng(0)
    T, dx = 3, HAND_OBJECT.dim
    policy = LinearGaussianPolicy(K=0.01 * rng.normal(size=(T, 40, dx)), k=0.3 * rng.normal(size=(T, 40)),
                                  chol=np.tile(0.3 * np.eye(40), (T, 1, 1)), dt=CONTROL_PERIOD_S)
    samples = []
    for sim in (task, SimSettings.from_parameters(task.ros_parameters(changed_only=True))):
        source = InProcessSampleSource(sim, HAND_OBJECT, driver="mock")
        assert source.settings == replace(task, driver="mock")
        samples.append(source.run(policy, request))
        source.close()
    np.testing.assert_array_equal(samples[0].states, samples[1].states)
    # In process, nothing goes through parameter names: a mapping of them is refused.
    with pytest.raises(TypeError, match="expected SimSettings"):
        InProcessSampleSource(task.ros_parameters(changed_only=True), HAND_OBJECT, driver="mock")
