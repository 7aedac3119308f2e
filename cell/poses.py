"""Rotations of tools and pieces in the cell (world frame: z up)."""

import numpy as np


def yaw_of(rotation: np.ndarray) -> float:
    """Angle (rad) of a frame's x axis from world x, about z."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def turn_about_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tool_down(yaw: float) -> np.ndarray:
    """Tool z pointing down, its x (the fingers' opening) at `yaw` rad from world x."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


# A half turn about x: a piece turned over.
FLIP = np.diag([1.0, -1.0, -1.0])


def upright_on(frame: np.ndarray, piece: np.ndarray, yaw_deg: float | None, flipped: bool = False) -> np.ndarray:
    """The rotation that stands a piece on a frame (its z along the frame's z; against it when
    `flipped`: turned over), turned about that axis to `yaw_deg` from world x, or keeping the
    piece's yaw when None."""
    yaw = np.radians(yaw_deg) if yaw_deg is not None else yaw_of(piece)
    return frame @ turn_about_z(yaw - yaw_of(frame)) @ (FLIP if flipped else np.eye(3))


def slerp(q0: np.ndarray, q1: np.ndarray, fraction: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (w, x, y, z), the short way round."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: linear is exact enough and avoids dividing by sin(0)
        q = q0 + fraction * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = np.arccos(dot)
    return (np.sin((1 - fraction) * angle) * q0 + np.sin(fraction * angle) * q1) / np.sin(angle)


def tool_facing(normal: np.ndarray, roll_up: bool) -> np.ndarray:
    """Tool z into a face whose outward normal is `normal` (not vertical), the tool's x (the
    fingers' opening) along world z, up or down."""
    z = -np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    x = np.array([0.0, 0.0, 1.0 if roll_up else -1.0])
    x = x - (x @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
