"""The assembly cell as a MuJoCo scene, composed with MjSpec from the robot file and the layout."""

import re
from pathlib import Path

import mujoco
import numpy as np

from cell.layout import (
    POCKET_WALL_HEIGHT,
    POCKET_WALL_THICKNESS,
    WAREHOUSE_PLATE_THICKNESS,
    Layout,
    LayoutError,
    Warehouse,
    load_layout,
)

ROBOT_XML = Path(__file__).resolve().parents[1] / "assets" / "yumi" / "yumi.xml"

# Collision bits of assets/yumi/yumi.xml: 1 body and cell, 2 right arm, 4 left arm.
CELL_CONTYPE, CELL_CONAFFINITY = 1, 7
# Polypropylene on 3D-printed PLA and on the gripper: a dry plastic contact.
PIECE_FRICTION = (0.6, 0.01, 0.0005)
GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}
COLORS = {
    "table": (0.72, 0.6, 0.45, 1.0),
    "leg": (0.3, 0.3, 0.32, 1.0),
    "printed": (0.92, 0.92, 0.9, 1.0),
    "support": (0.2, 0.55, 0.3, 1.0),
    "metal": (0.5, 0.52, 0.55, 1.0),
    "knob": (0.8, 0.1, 0.1, 1.0),
    "cardboard": (0.7, 0.55, 0.35, 1.0),
    "human_area": (0.3, 0.5, 0.9, 0.25),
}


def _padded(values: object) -> list[float]:
    """MjSpec sizes are always three numbers."""
    size = [float(v) for v in np.atleast_1d(values)]
    return size + [0.0] * (3 - len(size))


def _static_geom(body: mujoco.MjsBody, name: str, kind: str, pos: object, size: object,
                 color: str, collides: bool = True, quat: object = (1.0, 0.0, 0.0, 0.0)) -> None:
    body.add_geom(
        name=name, type=GEOM_TYPES[kind], pos=[float(v) for v in pos], size=_padded(size),
        quat=[float(v) for v in quat], rgba=COLORS[color],
        contype=CELL_CONTYPE if collides else 0, conaffinity=CELL_CONAFFINITY if collides else 0,
        group=0 if collides else 1,
    )


def _add_surroundings(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(name="overhead", pos=[0.4, 0.0, 3.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05],
                            rgba=[0.55, 0.57, 0.6, 1], contype=CELL_CONTYPE, conaffinity=CELL_CONAFFINITY)


def _add_table(spec: mujoco.MjSpec, layout: Layout) -> None:
    table = layout.table
    body = spec.worldbody.add_body(name="table", pos=[*table.center, table.top_height])
    size_x, size_y, thickness = table.size
    _static_geom(body, "table_top", "box", [0, 0, -thickness / 2], table.size / 2, "table")
    leg_length = table.top_height - thickness
    inset = 2 * table.leg_radius
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)], start=1):
        pos = [sx * (size_x / 2 - inset), sy * (size_y / 2 - inset), -thickness - leg_length / 2]
        _static_geom(body, f"table_leg_{i}", "cylinder", pos, [table.leg_radius, leg_length / 2], "leg")
    human = spec.worldbody.add_body(name="human_area", pos=[*layout.human_area_center, table.top_height])
    _static_geom(human, "human_area_mat", "box", [0, 0, 0.0005], [*layout.human_area_size / 2, 0.0005],
                 "human_area", collides=False)


def _add_warehouse(spec: mujoco.MjSpec, layout: Layout, warehouse: Warehouse) -> None:
    """A printed plate with a grid of low walls forming the 6 pockets."""
    top = layout.table.top_height
    body = spec.worldbody.add_body(name=f"warehouse_{warehouse.name}", pos=[*warehouse.center, top])
    half = warehouse.size / 2
    plate_top = WAREHOUSE_PLATE_THICKNESS
    _static_geom(body, f"warehouse_{warehouse.name}_plate", "box",
                 [0, 0, plate_top - WAREHOUSE_PLATE_THICKNESS / 2],
                 [*half, WAREHOUSE_PLATE_THICKNESS / 2], "printed")
    pockets = np.array(warehouse.grid) * warehouse.pitch
    wall_z = plate_top + POCKET_WALL_HEIGHT / 2
    for axis in (0, 1):
        other = 1 - axis
        for k in range(warehouse.grid[axis] + 1):
            pos = np.zeros(3)
            pos[axis] = -pockets[axis] / 2 + k * warehouse.pitch[axis]
            pos[2] = wall_z
            size = np.zeros(3)
            size[axis] = POCKET_WALL_THICKNESS / 2
            size[other] = pockets[other] / 2 + POCKET_WALL_THICKNESS / 2
            size[2] = POCKET_WALL_HEIGHT / 2
            _static_geom(body, f"warehouse_{warehouse.name}_wall_{'xy'[axis]}{k}", "box", pos, size, "printed")


def _add_caps_support(spec: mujoco.MjSpec, layout: Layout) -> None:
    support = layout.caps_support
    body = spec.worldbody.add_body(name="caps_support", pos=[*support.center, layout.table.top_height])
    _static_geom(body, "caps_support_block", "box", [0, 0, support.size[2] / 2], support.size / 2, "support")
    large_r = layout.pieces["large_cap"].geoms[0].size[0]
    small_r = layout.pieces["small_cap"].geoms[0].size[0]
    # Low seat discs centre each cap on the block.
    for name, seat, radius in (("large_cap_seat", support.large_cap_seat, 0.8 * large_r),
                               ("small_cap_seat", support.small_cap_seat, 0.8 * small_r)):
        _static_geom(body, f"caps_support_{name}", "cylinder", [*seat, support.size[2] + 0.002],
                     [radius, 0.002], "support")


def _add_hand_press(spec: mujoco.MjSpec, layout: Layout) -> None:
    press = layout.hand_press
    top = layout.table.top_height
    body = spec.worldbody.add_body(name="hand_press", pos=[*press.center, top])
    bx, by, bz = press.base_size
    _static_geom(body, "hand_press_base", "box", [0, 0, bz / 2], press.base_size / 2, "metal")
    column = 0.02
    column_x = bx / 2 - column
    _static_geom(body, "hand_press_column", "box", [column_x, 0, bz + press.column_height / 2],
                 [column, column, press.column_height / 2], "metal")
    head_z = bz + press.column_height - 0.03
    _static_geom(body, "hand_press_head", "box", [column_x / 2, 0, head_z], [column_x / 2 + column, 0.025, 0.03],
                 "metal")
    _static_geom(body, "hand_press_ram", "cylinder", [0, 0, head_z - 0.06], [0.012, 0.03], "metal")
    knob = press.knob_center(top) - np.array([*press.center, top])
    # The lever: a capsule turned from z onto x, from the press axis to the knob.
    _static_geom(body, "hand_press_lever", "capsule", [knob[0] / 2, 0, knob[2]],
                 [0.008, abs(knob[0]) / 2], "metal", quat=[np.sqrt(0.5), 0, np.sqrt(0.5), 0])
    _static_geom(body, "hand_press_knob", "sphere", knob, [press.knob_radius], "knob")


def _add_box(spec: mujoco.MjSpec, layout: Layout) -> None:
    box = layout.box
    body = spec.worldbody.add_body(name="box", pos=[*box.center, layout.table.top_height])
    sx, sy, sz = box.size
    w = box.wall
    _static_geom(body, "box_floor", "box", [0, 0, w / 2], [sx / 2, sy / 2, w / 2], "cardboard")
    for name, pos, size in (
        ("box_wall_front", [sx / 2 - w / 2, 0, sz / 2], [w / 2, sy / 2, sz / 2]),
        ("box_wall_back", [-sx / 2 + w / 2, 0, sz / 2], [w / 2, sy / 2, sz / 2]),
        ("box_wall_left", [0, sy / 2 - w / 2, sz / 2], [sx / 2 - w, w / 2, sz / 2]),
        ("box_wall_right", [0, -sy / 2 + w / 2, sz / 2], [sx / 2 - w, w / 2, sz / 2]),
    ):
        _static_geom(body, name, "box", pos, size, "cardboard")


def _add_pieces(spec: mujoco.MjSpec, layout: Layout, free_pieces: bool) -> np.ndarray:
    """One piece per warehouse cell; returns their qpos (position, unit quaternion) when free."""
    qpos = []
    for placement in layout.piece_placements():
        body = spec.worldbody.add_body(name=placement.body, pos=placement.pos.tolist())
        if free_pieces:
            body.add_freejoint(name=f"{placement.body}_free")
            qpos.extend([*placement.pos, 1.0, 0.0, 0.0, 0.0])
        for index, geom in enumerate(placement.kind.geoms):
            body.add_geom(
                name=f"{placement.body}_geom_{index}", type=GEOM_TYPES[geom.type], size=_padded(geom.size),
                pos=geom.pos.tolist(), mass=geom.mass, rgba=placement.kind.rgba,
                contype=CELL_CONTYPE, conaffinity=CELL_CONAFFINITY, friction=PIECE_FRICTION,
            )
    return np.array(qpos)


def build_scene_spec(layout: Layout, free_pieces: bool = True) -> mujoco.MjSpec:
    """The cell: the robot file on the table, the static elements and the pieces.

    With free_pieces=False the pieces are welded where they stand: the same geometry with only the
    robot's degrees of freedom, which is what inverse kinematics needs.
    """
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    spec.modelname = "yumi_cell"
    robot_keys = {key.name: np.array(key.qpos) for key in spec.keys}
    spec.body("yumi_body").pos = [*layout.robot_base, layout.table.top_height]
    _add_surroundings(spec)
    _add_table(spec, layout)
    for warehouse in layout.warehouses.values():
        _add_warehouse(spec, layout, warehouse)
    _add_caps_support(spec, layout)
    _add_hand_press(spec, layout)
    _add_box(spec, layout)
    piece_qpos = _add_pieces(spec, layout, free_pieces)
    # The robot's joints come first in qpos (its body is the first in the tree); the pieces follow.
    for key in spec.keys:
        key.qpos = np.concatenate([robot_keys[key.name], piece_qpos])
    return spec


def compile_scene_spec(spec: mujoco.MjSpec, layout: Layout) -> mujoco.MjModel:
    """Compile the cell built from `layout`.

    load_layout refuses the sizes MuJoCo is known to reject; should MuJoCo still refuse the
    scene, the layout is at fault (the robot file is fixed), so the error names the layout file
    and the element MuJoCo names.
    """
    try:
        return spec.compile()
    except ValueError as error:
        message = str(error).removeprefix("Error: ")
        found = re.search(r"Element name '([^']*)', id (\d+)", message)
        element = "scene"
        if found and found.group(1):
            element = f"scene element {found.group(1)}"
        elif found and message.splitlines()[0].endswith("in geom"):
            geom = spec.geoms[int(found.group(2))]  # unnamed: say whose geom it is
            element = f"scene geom {found.group(2)} of body {geom.parent.name}"
        raise LayoutError(layout.path, element, f"MuJoCo refuses the scene: {message.splitlines()[0]}") from None


def compile_scene(layout: Layout | None = None, free_pieces: bool = True) -> mujoco.MjModel:
    """Compile the cell of `layout` (the default layout file when None)."""
    layout = layout or load_layout()
    return compile_scene_spec(build_scene_spec(layout, free_pieces), layout)
