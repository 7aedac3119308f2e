"""The moving cell as a rerun recording: geometry once, each moving body's pose over simulated time.

Geoms are logged once, static, in their body's frame under `cell/<body>/<geom>`; a body that can
move (anything not welded to the world) gets its world pose on `cell/<body>` at `rate_hz` of
simulated time, so the viewer composes the two. Time line: `sim_time`.
"""

import mujoco
import numpy as np
import rerun as rr

from cell.rerun_scene import COLLISION_GROUP, geom_shape

TIMELINE = "sim_time"
DEFAULT_RATE_HZ = 30.0
# Pose change (m, and quaternion units) below which a body counts as not having moved.
POSE_RESOLUTION = 1e-5


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """rerun quaternions are x, y, z, w; MuJoCo's are w, x, y, z."""
    return np.roll(wxyz, -1)


def body_entity_path(model: mujoco.MjModel, body: int) -> str:
    return f"cell/{model.body(body).name or f'body_{body}'}"


class PoseRecorder:
    """Logs a simulation to a rerun recording; call `log(data)` every physics step."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, recording: rr.RecordingStream,
                 rate_hz: float = DEFAULT_RATE_HZ, time_offset: float = 0.0) -> None:
        self.model, self.recording = model, recording
        self.period = 1.0 / rate_hz
        self.time_offset = time_offset
        self._next_time = -np.inf
        # Bodies welded to the world never move; everything else is logged over time.
        self.moving = np.array([b for b in range(1, model.nbody) if model.body_weldid[b] != 0], dtype=int)
        self._logged_pose = np.full((self.moving.size, 7), np.nan)
        self._log_geometry(data)

    def _log_geometry(self, data: mujoco.MjData) -> None:
        model, recording = self.model, self.recording
        recording.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for body in range(model.nbody):
            recording.log(body_entity_path(model, body),
                          rr.Transform3D(translation=data.xpos[body], quaternion=_xyzw(data.xquat[body])),
                          static=model.body_weldid[body] == 0)
        for geom in range(model.ngeom):
            shape = geom_shape(model, geom)
            # The robot's collision capsules duplicate its visual geoms: the recording shows what a person sees.
            if shape is None or model.geom_group[geom] == COLLISION_GROUP:
                continue
            path = f"{body_entity_path(model, model.geom_bodyid[geom])}/{model.geom(geom).name or f'geom_{geom}'}"
            recording.log(path, rr.Transform3D(translation=model.geom_pos[geom],
                                               quaternion=_xyzw(model.geom_quat[geom])), static=True)
            recording.log(path, shape, static=True)

    def log(self, data: mujoco.MjData, force: bool = False) -> None:
        """Log the moving bodies' poses if a recording period has passed (or `force`)."""
        if not force and data.time < self._next_time:
            return
        self._next_time = data.time + self.period
        self.recording.set_time(TIMELINE, duration=self.time_offset + data.time)
        pose = np.hstack([data.xpos[self.moving], data.xquat[self.moving]])
        # A body at rest (most pieces, most of the time) is not logged again: the viewer holds its pose.
        changed = ~(np.abs(pose - self._logged_pose) < POSE_RESOLUTION).all(axis=1)
        for index in np.flatnonzero(changed):
            body = self.moving[index]
            self.recording.log(body_entity_path(self.model, body),
                               rr.Transform3D(translation=pose[index, :3], quaternion=_xyzw(pose[index, 3:])))
        self._logged_pose[changed] = pose[changed]

    def annotate(self, entity: str, text: str, time: float) -> None:
        """A text entry (a sub-agent's current sub-action, a failure) at simulated time `time`."""
        self.recording.set_time(TIMELINE, duration=self.time_offset + time)
        self.recording.log(entity, rr.TextLog(text))
