"""The moving cell as a rerun recording: geometry once, each moving body's pose over simulated time.

Geoms are logged once, static, in their body's frame under `cell/<body>/<geom>`; a body that can
move (anything not welded to the world) gets its world pose on `cell/<body>` at `rate_hz` of
simulated time, so the viewer composes the two. Time line: `sim_time`.
"""

from collections.abc import Iterator
from contextlib import contextmanager

import mujoco
import numpy as np
import rerun as rr

from cell.rerun_scene import COLLISION_GROUP, geom_shape

TIMELINE = "sim_time"
DEFAULT_RATE_HZ = 30.0
# Pose change (m, and quaternion units) below which a body counts as not having moved.
POSE_RESOLUTION = 1e-5
# Frames kept in memory before they are sent (about 30 s of simulated time at 30 Hz).
FLUSH_FRAMES = 1000


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """rerun quaternions are x, y, z, w; MuJoCo's are w, x, y, z."""
    return np.roll(wxyz, -1, axis=-1)


def body_entity_path(model: mujoco.MjModel, body: int) -> str:
    return f"cell/{model.body(body).name or f'body_{body}'}"


class PoseRecorder:
    """Logs a simulation to a rerun recording; call `log(data)` every physics step and `flush()`
    at the end. Poses are kept in memory and sent per body as columns (one message per body and
    batch, not one per body and frame: logging frame by frame cost more than the physics)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, recording: rr.RecordingStream,
                 rate_hz: float = DEFAULT_RATE_HZ, time_offset: float = 0.0) -> None:
        self.model, self.recording = model, recording
        self.period = 1.0 / rate_hz
        self.time_offset = time_offset
        self._next_time = -np.inf
        # Bodies welded to the world never move; everything else is logged over time.
        self.moving = np.array([b for b in range(1, model.nbody) if model.body_weldid[b] != 0], dtype=int)
        self._paths = [body_entity_path(model, body) for body in self.moving]
        self._logged_pose = np.full((self.moving.size, 7), np.nan)
        self._times: list[float] = []
        self._poses: list[np.ndarray] = []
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
        """Keep the moving bodies' poses if a recording period has passed (or `force`)."""
        if not force and data.time < self._next_time:
            return
        self._next_time = data.time + self.period
        self._times.append(self.time_offset + data.time)
        self._poses.append(np.hstack([data.xpos[self.moving], data.xquat[self.moving]]))
        if len(self._times) >= FLUSH_FRAMES:
            self.flush()

    def flush(self) -> None:
        """Send the poses kept so far: per body, the frames in which it moved."""
        if not self._times:
            return
        times, poses = np.array(self._times), np.stack(self._poses)  # (frames, bodies, 7)
        self._times, self._poses = [], []
        previous = np.concatenate([self._logged_pose[None], poses[:-1]])
        # A body at rest (most pieces, most of the time) is not logged again: the viewer holds its pose.
        changed = ~(np.abs(poses - previous) < POSE_RESOLUTION).all(axis=2)
        for index in np.flatnonzero(changed.any(axis=0)):
            frames = np.flatnonzero(changed[:, index])
            rr.send_columns(self._paths[index], indexes=[rr.TimeColumn(TIMELINE, duration=times[frames])],
                            columns=rr.Transform3D.columns(translation=poses[frames, index, :3],
                                                           quaternion=_xyzw(poses[frames, index, 3:])),
                            recording=self.recording)
        self._logged_pose = poses[-1]

    def annotate(self, entity: str, text: str, time: float) -> None:
        """A text entry (a sub-agent's current sub-action, a failure) at simulated time `time`."""
        self.recording.set_time(TIMELINE, duration=self.time_offset + time)
        self.recording.log(entity, rr.TextLog(text))

    def log_scalar(self, entity: str, value: float, time: float) -> None:
        """A number on a plot over simulated time (a cycle time, a step's duration)."""
        self.recording.set_time(TIMELINE, duration=self.time_offset + time)
        self.recording.log(entity, rr.Scalars(value))


@contextmanager
def recording(cell: "object", stream: rr.RecordingStream | None, time_offset: float = 0.0) -> Iterator[PoseRecorder | None]:
    """While in the block, every physics step of `cell` (a CellSim) is logged to `stream` (nothing
    without one); the poses kept are sent at its end, however it ends."""
    recorder = None if stream is None else PoseRecorder(cell.model, cell.data, stream, time_offset=time_offset)
    cell.recorder = recorder
    try:
        yield recorder
    finally:
        cell.recorder = None
        if recorder is not None:
            recorder.flush()
