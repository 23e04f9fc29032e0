"""Every topic, service, parameter and executable name of the ADROIT graph.

Names are relative: a node created in namespace ``/adroit`` (the default) or in
a worker namespace such as ``/adroit/w0`` resolves them there. ``/clock`` and
``/diagnostics`` are absolute, as in every ROS 2 system.
"""

DEFAULT_NAMESPACE = "/adroit"

# Topics (docs/architecture.md, "The message contract").
JOINT_STATES = "joint_states"
CYLINDER_STATES = "cylinder_states"
TACTILE_STATES = "tactile_states"
MOCAP_MARKERS = "mocap/markers"
MOCAP_OBJECT_POSE = "mocap/object_pose"
MOCAP_OBJECT_TWIST = "mocap/object_twist"
VALVE_COMMANDS = "valve_commands"
GLOVE_JOINT_STATES = "glove/joint_states"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
POLICY = "policy"
SAMPLES = "samples"

SENSOR_TOPICS = (
    JOINT_STATES,
    CYLINDER_STATES,
    TACTILE_STATES,
    MOCAP_MARKERS,
    MOCAP_OBJECT_POSE,
    MOCAP_OBJECT_TWIST,
)

# Services and the one action.
RESET = "reset"
RUN_EPISODE = "run_episode"
"""The controller's action (adroit_interfaces/action/RunEpisode): one episode, with feedback and cancel."""
HAND_INFO = "hand_info"
"""The sim's latched description of its driver (std_msgs/String, JSON; see adroit_sim_node.driver.Capabilities)."""
CONFIRM_RESET = "~/confirm_reset"
"""The learner's service (std_srvs/Trigger) a person calls once the object is placed for the next episode."""

# Frames.
WORLD_FRAME = "world"

# Executables, as (package, executable) for `ros2 run`.
EXECUTABLES = {
    "adroit_sim_node": ("sim",),
    "adroit_policy_node": ("policy", "teleop"),
    "adroit_learner_node": ("learner", "operator"),
}

# Parameters shared by more than one node.
PARAM_TIMING = "timing"
TIMING_REALTIME = "realtime"
TIMING_LOCKSTEP = "lockstep"
TIMINGS = (TIMING_REALTIME, TIMING_LOCKSTEP)

# Simulated hardware parameters.
PARAM_DRIVER = "driver"
PARAM_SCENE = "scene"
PARAM_OBJECT = "object"
PARAM_PUBLISH_RATE = "publish_rate"
PARAM_SUPPLY_PRESSURE = "supply_pressure_kpa"
PARAM_TIME_CONSTANT = "time_constant_s"
PARAM_PNEUMATICS_MODEL = "pneumatics_model"
PARAM_LOCKED_JOINTS = "locked_joints"
PARAM_FINGER_FORCE = "finger_force_n"
PARAM_WRIST_FORCE = "wrist_force_n"
PARAM_COMMAND_TIMEOUT = "command_timeout_s"
PARAM_RESET_MATCH_TIMEOUT = "reset_match_timeout_s"
PARAM_DRIVER_TIMEOUT = "driver_timeout_s"
PARAM_DRIVER_RESET_TIMEOUT = "driver_reset_timeout_s"
PARAM_DRIVER_FAULT_LIMIT = "driver_fault_limit"
PARAM_HOMING_TIMEOUT = "homing_timeout_s"
PARAM_DRIVER_MEASURES = "driver_info.measures"
PARAM_DRIVER_CAN_RESET = "driver_info.can_reset"
PARAM_DRIVER_CAN_STEP = "driver_info.can_step"
PARAM_INITIAL_POSE = "initial_state.hand_pose"
PARAM_INITIAL_HEADING = "initial_state.heading_rad"
PARAM_INITIAL_NOISE = "initial_state.noise_fraction"
PARAM_INITIAL_SEED = "initial_state.seed"
PARAM_NOISE_PREFIX = "noise."

# Controller parameters.
PARAM_RATE_HZ = "rate_hz"
PARAM_STATE_LAYOUT = "state_layout"
PARAM_MAX_SENSOR_AGE = "max_sensor_age_s"
PARAM_EPISODE_TICKS = "episode.ticks"
PARAM_EPISODE_NOISE_SEED = "episode.noise_seed"
PARAM_EPISODE_NOISE_SCALE = "episode.noise_scale"
PARAM_EPISODE_NOISE_SIGMA = "episode.noise_sigma_steps"
PARAM_POLICY_VERSION = "policy_version"
PARAM_TELEOP_GAIN = "gain"

# Learner parameters.
PARAM_TASK = "task"
PARAM_VARIANT = "variant"
PARAM_ITERATIONS = "iterations"
PARAM_SAMPLES = "samples_per_iteration"
PARAM_OUTPUT_DIR = "output_dir"
PARAM_WORKERS = "workers"

# Node names (the node's own name inside its namespace).
SIM_NODE = "sim"
POLICY_NODE = "policy"
TELEOP_NODE = "teleop"
LEARNER_NODE = "learner"

# Simulated hardware: scene orientation (positioning), and noise parameter groups
# ("noise.<group>", the fields of adroit_sim_node.mocap.NoiseConfig). Every sim parameter
# is a field of adroit_sim_node.settings.SimSettings (its table `PARAMETERS`).
PARAM_GRAVITY = "gravity"
PARAM_NOISE_GROUPS = (
    "joint_position_rad",
    "joint_velocity_rad_s",
    "pressure_kpa",
    "touch_n",
    "marker_position_m",
    "marker_velocity_m_s",
)
ACTIVE_POLICY = "active_policy"  # the controller re-publishes its active policy here (type of POLICY, latched)
