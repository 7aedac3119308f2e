"""The YuMi assembly cell in MuJoCo: layout, scene, reachability and rerun logging of the scene."""

import os

# Pictures and videos of the cell render offscreen (no display here): MuJoCo picks its OpenGL
# platform when first imported, so before any module of this package imports it. A user's own
# choice (osmesa, glfw) stands.
os.environ.setdefault("MUJOCO_GL", "egl")
