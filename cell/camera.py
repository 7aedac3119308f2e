"""The fixed view of the cell that a person is shown: the video's camera and the recording's 3-D
view, from the human's side of the table, above it, the robot, the warehouses and the box in frame."""

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class CellView:
    """A camera looking at `look_at` from `distance` away, `azimuth` degrees about z from world x
    (the direction it looks in) and `elevation` degrees below the horizontal (MuJoCo's free camera)."""

    look_at: tuple[float, float, float] = (0.36, 0.0, 0.80)
    distance: float = 1.75
    azimuth: float = 200.0
    elevation: float = -38.0

    def forward(self) -> np.ndarray:
        """The unit vector the camera looks along."""
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])

    def eye(self) -> np.ndarray:
        """Where the camera is."""
        return np.asarray(self.look_at) - self.distance * self.forward()

    def mjv_camera(self) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.look_at
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation
        return camera


CELL_VIEW = CellView()
