"""The static cell as a rerun recording: every geom at its pose, named by its body."""

import mujoco
import numpy as np
import rerun as rr

from twin.atomic import PendingOutput
from twin.rrd import write_recording

APPLICATION_ID = "yumi_cell"
# Collision geoms of the robot overlap its visual geoms; they go under their own root to be toggled.
COLLISION_GROUP = 3
# Half the side of a plane as logged (m): the table (1.2 x 1.7 m about x 0.25) and a margin round it.
SHOWN_PLANE_HALF_EXTENT = 1.2


def geom_entity_path(model: mujoco.MjModel, geom: int) -> str:
    """`cell/<body>/<geom>` (or `collision/...` for the robot's collision geoms)."""
    body = model.body(model.geom_bodyid[geom]).name or "world"
    name = model.geom(geom).name or f"geom_{geom}"
    root = "collision" if model.geom_group[geom] == COLLISION_GROUP else "cell"
    return f"{root}/{body}/{name}"


def _color(model: mujoco.MjModel, geom: int) -> np.ndarray:
    material = model.geom_matid[geom]
    rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]
    return (np.clip(rgba, 0.0, 1.0) * 255).astype(np.uint8)


def geom_shape(model: mujoco.MjModel, geom: int) -> object | None:
    """The rerun archetype of one MuJoCo primitive in the geom's own frame."""
    size, color = model.geom_size[geom], [_color(model, geom)]
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_PLANE:
        # The floor shown as far as the table needs: the scene's 6 m floor made the cell a speck.
        half = np.minimum(size[:2], SHOWN_PLANE_HALF_EXTENT)
        return rr.Boxes3D(half_sizes=[[half[0], half[1], 1e-4]], colors=color, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        # A rerun capsule runs from 0 to `length` along z; a MuJoCo capsule is centred.
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                             colors=color)
    return None


def log_static_scene(model: mujoco.MjModel, data: mujoco.MjData, recording: rr.RecordingStream) -> int:
    """Log every primitive geom at its pose in `data` as static data; returns how many were logged."""
    recording.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    logged = 0
    for geom in range(model.ngeom):
        shape = geom_shape(model, geom)
        if shape is None:
            continue
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, data.geom_xmat[geom])
        path = geom_entity_path(model, geom)
        # rerun quaternions are x, y, z, w; MuJoCo's are w, x, y, z.
        recording.log(path, rr.Transform3D(translation=data.geom_xpos[geom], quaternion=np.roll(quaternion, -1)),
                      static=True)
        recording.log(path, shape, static=True)
        logged += 1
    return logged


def write_scene_recording(model: mujoco.MjModel, data: mujoco.MjData, output: PendingOutput) -> int:
    """Write the static scene as a recording into `output`; returns the number of geoms logged."""
    return write_recording(output, APPLICATION_ID, lambda recording: log_static_scene(model, data, recording))
