"""The ADROIT hand model, built in code with `mujoco.MjSpec` (docs/sim.md, "The model").

From the ADROIT files that gymnasium-robotics ships (`adroit_model.xml`: the 24-joint
hand; `adroit_assets.xml`: defaults, meshes, the 44 fixed tendons, the position
servos and the sensors) we build: the hand on a fixed mount, its 40 antagonistic
and 4 DIP-PIP coupling tendons, its 21 touch sites, no position servos, no arm,
and 40 pull-only tendon actuators named after the cylinders. Every element is
found by name (`adroit_msgs_py.layout`); nothing depends on element order in a file.

Actuator convention: actuator `c` pulls tendon ``T_c`` with force f >= 0 N (gear -1), so
its joint torque is -coef * f: pulling shortens the tendon. Under the first-order
pneumatics f = ctrl; under the chamber law (`chamber`) the actuator holds the chamber's
absolute pressure as its activation, filtered exactly towards ctrl, the valve's target
pressure, and f = A (act - P_atm), clamped to [0, the law's largest force]. In every
`CYLINDER_PAIRS` entry the first tendon has the positive coefficient, so the first
cylinder drives its joint towards negative angles and the second towards positive
angles (finger J2/J1 flexion, wrist WRJ1/WRJ0 positive, THJ3 flexion...).

Solver (`configure_solver`): 2 ms step (`adroit_msgs_py.timing.PHYSICS_STEP_S`), implicitfast
integrator, Newton solver with at most 20 iterations and no noslip iterations. The shipped
files ask for 20 noslip iterations, which roughly triples the cost of a step; noslip only
removes the small residual slip of soft contacts, which at 2 ms and the hand's slow contact
motions is not visible (see docs/sim.md for the check).
"""

from __future__ import annotations

import functools
import importlib.util
import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from adroit_msgs_py.layout import (
    COUPLING_TENDONS,
    CYLINDER_NAMES,
    JOINT_NAMES,
    MARKER_NAMES,
    TENDON_PREFIX,
    TOUCH_SITE_NAMES,
)
from adroit_msgs_py.timing import PHYSICS_STEP_S
from adroit_sim_node import scenes
from adroit_sim_node.chamber import CLOSED_TIME_CONSTANT_S
from adroit_sim_node.pneumatics import ATMOSPHERE_KPA, KPA, PNEUMATICS_CHAMBER, PneumaticsConfig

HAND_ROOT_BODY = "wrist"
PALM_BODY = "palm"
MOUNT_BODY = "mount"
TUBE_BODY = "tube"
TUBE_JOINT = "tube_free"
TABLE_GEOM = "table"
HAND_MATERIALS = ("MatColl", "MatViz")
# Contact bits: the hand's collision geoms are contype 1 / conaffinity 0 (ADROIT
# defaults, they touch only what has conaffinity 1). The table uses bit 2 only, so
# hand-table contact is off (paper 7.1) while the tube (bits 1 and 2) touches both.
TABLE_CONTACT_BITS = 2
TUBE_CONTACT_BITS = 3


def adroit_asset_dir() -> Path:
    """The directory of the ADROIT files inside the installed gymnasium_robotics.

    Found with importlib without importing the package (whose import registers
    every gymnasium environment).
    """
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("gymnasium_robotics is not installed; it ships the ADROIT model files")
    path = Path(spec.submodule_search_locations[0]) / "envs" / "assets" / "adroit_hand"
    if not (path / "adroit_model.xml").is_file():
        raise FileNotFoundError(f"ADROIT model files not found in {path}")
    return path


def load_hand_spec() -> mujoco.MjSpec:
    """The shipped hand and assets under a `MOUNT_BODY` at the world origin, paths fixed."""
    assets = adroit_asset_dir()
    xml = (
        f'<mujoco model="adroit_pneumatic">'
        f'<include file="{assets / "adroit_assets.xml"}"/>'
        f'<worldbody><body name="{MOUNT_BODY}"><include file="{assets / "adroit_model.xml"}"/>'
        f"</body></worldbody></mujoco>"
    )
    spec = mujoco.MjSpec.from_string(xml)
    spec.meshdir = str(assets / "resources" / "meshes")
    for mesh in spec.meshes:
        mesh.file = os.path.basename(mesh.file)
    spec.body(HAND_ROOT_BODY).pos = [0.0, 0.0, 0.0]
    return spec


def strip_unused(spec: mujoco.MjSpec) -> None:
    """Remove the position servos, their force sensors, the joint sensors and unused assets.

    The shipped files reference textures that they do not ship; the hand needs
    only `HAND_MATERIALS`. Joint positions are read from the state directly.
    """
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for sensor in list(spec.sensors):
        if sensor.type != mujoco.mjtSensor.mjSENS_TOUCH:
            spec.delete(sensor)
    for material in list(spec.materials):
        if material.name not in HAND_MATERIALS:
            spec.delete(material)
    for texture in list(spec.textures):
        spec.delete(texture)


def add_tendon_actuators(spec: mujoco.MjSpec, pneumatics: PneumaticsConfig) -> list:
    """40 pull-only actuators, one per cylinder, on tendon ``T_<cylinder>``; returns their handles.

    First-order law: ctrl is the tendon force in N, limited to [0, rated force]. Chamber law:
    the activation is the chamber's absolute pressure (kPa), MuJoCo's exact first-order
    filter (filterexact) takes it towards ctrl, the valve's target pressure (kPa absolute),
    with the time constant in dynprm[0] (the driver sets it every step; here a closed valve),
    and the force is A (act - P_atm), limited to [0, rated force] until the driver widens the
    range to the law's largest force.
    """
    rated = pneumatics.rated_force_n()
    force_per_kpa = pneumatics.piston_area_m2() * KPA
    chamber = pneumatics.model == PNEUMATICS_CHAMBER
    handles = []
    for name, force, per_kpa in zip(CYLINDER_NAMES, rated, force_per_kpa):
        act = spec.add_actuator(name=name, target=TENDON_PREFIX + name,
                                trntype=mujoco.mjtTrn.mjTRN_TENDON)
        act.gear[0] = -1.0  # pulling shortens the tendon
        if chamber:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = CLOSED_TIME_CONSTANT_S
            act.gainprm[0] = float(per_kpa)
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            act.biasprm[0] = -float(per_kpa) * ATMOSPHERE_KPA
            act.ctrllimited = False  # a target pressure, never clipped
            act.forcelimited = True  # pull-only
            act.forcerange = [0.0, float(force)]
        else:
            act.gainprm[0] = 1.0
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
            act.ctrllimited = True
            act.ctrlrange = [0.0, float(force)]
        handles.append(act)
    return handles


def configure_solver(spec: mujoco.MjSpec) -> None:
    """2 ms implicitfast, Newton <= 20 iterations, no noslip; MuJoCo's auto-reset off (we reset)."""
    opt = spec.option
    opt.timestep = PHYSICS_STEP_S
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = 20
    opt.noslip_iterations = 0
    opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET


def mount_hand(spec: mujoco.MjSpec, scene: scenes.SceneConfig):
    """Place the fixed mount of the hand; returns the mount body handle."""
    mount = spec.body(MOUNT_BODY)
    mount.pos = list(scene.mount_pos)
    mount.quat = list(scene.mount_quat)
    # A visual stub of the forearm, so renders show where the hand is fixed.
    mount.add_geom(name="forearm_stub", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.022, 0.03, 0],
                   pos=[0, 0, -0.05], contype=0, conaffinity=0, group=1, rgba=[0.3, 0.3, 0.35, 1])
    return mount


def add_floor(spec: mujoco.MjSpec, scene: scenes.SceneConfig):
    """A table plane at `TABLE_HEIGHT_M` (pickup) or a visual floor below the hand; returns the geom."""
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=[0.35, 0.35, 0.38], rgb2=[0.25, 0.25, 0.28])
    material = spec.add_material(name="grid")
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    material.texrepeat = [8, 8]
    bits = TABLE_CONTACT_BITS if scene.has_table else 0
    height = scenes.TABLE_HEIGHT_M if scene.has_table else 0.0
    return spec.worldbody.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE,
                                   size=[1.0, 1.0, 0.05], pos=[0, 0, height], material="grid",
                                   contype=bits, conaffinity=bits)


def add_object(spec: mujoco.MjSpec, obj: scenes.ObjectSpec):
    """The object: a free body (`TUBE_BODY`) with its solid geom along its x axis and a
    motion-capture marker site at each end."""
    half = obj.length_m / 2
    body = spec.worldbody.add_body(name=TUBE_BODY)
    body.add_freejoint(name=TUBE_JOINT)
    if obj.shape == scenes.CYLINDER:
        # Cylinders lie along their local z: turn it onto the body's x axis.
        shape = dict(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[obj.half_width_m, half, 0],
                     quat=[0.7071068, 0, 0.7071068, 0])
    else:
        shape = dict(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, obj.half_width_m, obj.half_width_m])
    body.add_geom(name="tube_geom", mass=obj.mass_kg, condim=4, contype=TUBE_CONTACT_BITS,
                  conaffinity=TUBE_CONTACT_BITS, rgba=[0.55, 0.35, 0.2, 1], **shape)
    for name, sign in zip(MARKER_NAMES, (1.0, -1.0)):
        body.add_site(name=name, pos=[sign * half, 0, 0], size=[0.006, 0, 0], rgba=[1, 0.2, 0.2, 1])
    return body


def add_view(spec: mujoco.MjSpec) -> None:
    """A light above the hand (renders)."""
    spec.worldbody.add_light(name="top", pos=[0, 0, 1.5], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


LOCK_SOLREF = (0.004, 1.0)
"""Time constant (s) and damping ratio of a joint lock: twice the 2 ms step, the stiffest MuJoCo
keeps stable, so the wrist's full 120 N cylinders move a locked joint by well under 0.02 rad."""


def add_joint_locks(spec: mujoco.MjSpec, joints: tuple[str, ...]) -> None:
    """Hold each joint at a fixed angle (equality ``lock_<joint>``; the angle is set at each reset
    in ``eq_data[id, 0]``): the model's own mechanical lock, whatever the valves do."""
    for joint in joints:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name=f"lock_{joint}", name1=joint,
                          objtype=mujoco.mjtObj.mjOBJ_JOINT, solref=list(LOCK_SOLREF))


def build_spec(scene: scenes.SceneConfig, pneumatics: PneumaticsConfig,
               locked_joints: tuple[str, ...] = ()) -> mujoco.MjSpec:
    """The full spec of `scene`: hand, actuators, solver, mount, floor/table, object, joint locks."""
    spec = load_hand_spec()
    strip_unused(spec)
    add_tendon_actuators(spec, pneumatics)
    configure_solver(spec)
    mount_hand(spec, scene)
    add_floor(spec, scene)
    if scene.has_object:
        add_object(spec, scene.object)
    add_joint_locks(spec, locked_joints)
    add_view(spec)
    return spec


@dataclass(frozen=True)
class HandModel:
    """A compiled model and the name-resolved indices of everything the driver reads.

    Attributes:
        model: the compiled MjModel.
        qpos_adr, dof_adr: (24,) qpos / dof address of each joint in `JOINT_NAMES` order.
        actuator_ids: (40,) actuator id of each cylinder in `CYLINDER_NAMES` order.
        touch_adr: (21,) sensordata address of each touch site in `TOUCH_SITE_NAMES` order.
        tube_qpos_adr, tube_dof_adr: the tube's free joint addresses, or -1 without a tube.
        marker_offsets: (2, 3) marker positions in the tube frame (m), `MARKER_NAMES` order.
        coupling_jacobian: (4, 24) joint coefficients of the `COUPLING_TENDONS`.
        lock_ids, locked_joints: the equality ids of the joint locks, and the indices in
            `JOINT_NAMES` of the joints they hold.
    """

    model: mujoco.MjModel
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    touch_adr: np.ndarray
    tube_qpos_adr: int
    tube_dof_adr: int
    marker_offsets: np.ndarray
    coupling_jacobian: np.ndarray
    lock_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    locked_joints: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def has_tube(self) -> bool:
        return self.tube_qpos_adr >= 0


def _ids(model: mujoco.MjModel, obj: mujoco.mjtObj, names) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, obj, n) for n in names], dtype=np.int64)
    missing = [n for n, i in zip(names, ids) if i < 0]
    if missing:
        raise KeyError(f"model has no {obj.name} named {missing}")
    return ids


def _tendon_rows(model: mujoco.MjModel, tendon_names) -> np.ndarray:
    """(len(tendon_names), 24) joint coefficients of fixed tendons, columns in `JOINT_NAMES` order."""
    joint_col = {int(j): c for c, j in enumerate(_ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINT_NAMES))}
    rows = np.zeros((len(tendon_names), len(JOINT_NAMES)))
    for r, tid in enumerate(_ids(model, mujoco.mjtObj.mjOBJ_TENDON, tendon_names)):
        start, count = model.tendon_adr[tid], model.tendon_num[tid]
        for w in range(start, start + count):
            if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise ValueError(f"tendon {tendon_names[r]} is not a fixed tendon")
            rows[r, joint_col[int(model.wrap_objid[w])]] = model.wrap_prm[w]
    return rows


def compile_hand(scene: scenes.SceneConfig, pneumatics: PneumaticsConfig,
                 locked_joints: tuple[str, ...] = ()) -> HandModel:
    """Compile `scene` (with `locked_joints` held fixed) and resolve every index by name."""
    model = build_spec(scene, pneumatics, locked_joints).compile()
    joints = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINT_NAMES)
    sensors = _ids(model, mujoco.mjtObj.mjOBJ_SENSOR, [f"ST_{s}" for s in TOUCH_SITE_NAMES])
    tube_q = tube_v = -1
    offsets = np.zeros((len(MARKER_NAMES), 3))
    if scene.has_object:
        jid = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, [TUBE_JOINT])[0]
        tube_q, tube_v = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
        offsets = model.site_pos[_ids(model, mujoco.mjtObj.mjOBJ_SITE, MARKER_NAMES)].copy()
    return HandModel(
        model=model,
        qpos_adr=model.jnt_qposadr[joints].copy(),
        dof_adr=model.jnt_dofadr[joints].copy(),
        actuator_ids=_ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, CYLINDER_NAMES),
        touch_adr=model.sensor_adr[sensors].copy(),
        tube_qpos_adr=tube_q,
        tube_dof_adr=tube_v,
        marker_offsets=offsets,
        coupling_jacobian=_tendon_rows(model, COUPLING_TENDONS),
        lock_ids=_ids(model, mujoco.mjtObj.mjOBJ_EQUALITY, [f"lock_{j}" for j in locked_joints]),
        locked_joints=np.array([JOINT_NAMES.index(j) for j in locked_joints], int),
    )


def tendon_jacobian(model: mujoco.MjModel | None = None) -> np.ndarray:
    """(40, 24) tendon length per joint angle (m/rad): rows `CYLINDER_NAMES`, columns `JOINT_NAMES`.

    Read by name from the compiled `model` (default: the positioning hand). A
    tendon's length is L = J[c] @ q; pulling cylinder c applies joint torques -J[c] * f.
    """
    if model is None:
        return _default_jacobian().copy()
    return _tendon_rows(model, [TENDON_PREFIX + c for c in CYLINDER_NAMES])


def tendon_length_range(model: mujoco.MjModel, jacobian: np.ndarray | None = None) -> np.ndarray:
    """(40, 2) shortest and longest length of each cylinder's tendon over the joint ranges, m.

    The cylinder tendons are fixed tendons, L = J q, linear in the joint angles (the rows
    `tendon_jacobian` reads, or `jacobian` if given): each extreme is at the joint limits,
    a sum over the joints of the smaller / larger of J lo and J hi. This is exact, and needs
    none of the simulation with which `mj_setLengthRange` finds the range of spatial tendons.
    The joints' coupling (DIP to PIP) is ignored: the range may be a little wider than
    reachable.
    """
    J = tendon_jacobian(model) if jacobian is None else jacobian
    joints = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINT_NAMES)
    unlimited = [n for n, j in zip(JOINT_NAMES, joints) if not model.jnt_limited[j]]
    if unlimited:
        raise ValueError(f"tendon length range: joints without limits {unlimited}")
    lo, hi = model.jnt_range[joints, 0], model.jnt_range[joints, 1]
    return np.stack([np.minimum(J * lo, J * hi).sum(axis=1), np.maximum(J * lo, J * hi).sum(axis=1)], axis=1)


@functools.lru_cache(maxsize=1)
def _default_jacobian() -> np.ndarray:
    scene = scenes.scene_config(scenes.POSITIONING)
    return tendon_jacobian(compile_hand(scene, PneumaticsConfig()).model)
