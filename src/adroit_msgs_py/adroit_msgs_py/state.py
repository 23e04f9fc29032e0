"""Assembly of the state vector x (docs/architecture.md, State and action layouts) from sensor readings.

The controller assembles x from the topics; the in-process sample source
assembles it from a driver reading. Both call `assemble_state`, so the two
paths agree bit for bit.
"""

from __future__ import annotations

import numpy as np

from adroit_msgs_py.geometry import quat_to_rotvec
from adroit_msgs_py.layout import N_CYLINDERS, N_JOINTS, PRESSURE_STATE_UNIT_KPA, StateLayout
from adroit_msgs_py.sensors import finite_vector


def assemble_state(
    layout: StateLayout,
    q: np.ndarray,
    qdot: np.ndarray,
    pressure_kpa: np.ndarray,
    obj_pos: np.ndarray | None = None,
    obj_quat_wxyz: np.ndarray | None = None,
    obj_linvel: np.ndarray | None = None,
    obj_angvel: np.ndarray | None = None,
) -> np.ndarray:
    """The state vector of `layout`.

    Args:
        q: (24,) joint positions, rad.
        qdot: (24,) joint velocities, rad/s.
        pressure_kpa: (40,) cylinder pressures, kPa gauge.
        obj_pos, obj_quat_wxyz, obj_linvel, obj_angvel: the object's pose and
            twist (m, unit quaternion, m/s, rad/s); required by object layouts.

    Returns:
        x: (layout.dim,) with pressures in bar and orientation as a rotation vector.
    """
    x = np.empty(layout.dim)
    x[layout.slice("q")] = finite_vector(q, "q", N_JOINTS)
    x[layout.slice("qdot")] = finite_vector(qdot, "qdot", N_JOINTS)
    x[layout.slice("pressure")] = finite_vector(pressure_kpa, "pressure", N_CYLINDERS) / PRESSURE_STATE_UNIT_KPA
    if layout.has_object:
        if obj_pos is None or obj_quat_wxyz is None or obj_linvel is None or obj_angvel is None:
            raise ValueError(f"layout {layout.name!r} needs the object's pose and twist")
        x[layout.slice("obj_pos")] = finite_vector(obj_pos, "obj_pos", 3)
        x[layout.slice("obj_rot")] = quat_to_rotvec(finite_vector(obj_quat_wxyz, "obj_quat", 4))
        x[layout.slice("obj_linvel")] = finite_vector(obj_linvel, "obj_linvel", 3)
        x[layout.slice("obj_angvel")] = finite_vector(obj_angvel, "obj_angvel", 3)
    return x
