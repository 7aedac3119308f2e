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
    Thread,
    Warehouse,
    load_layout,
)

ROBOT_XML = Path(__file__).resolve().parents[1] / "assets" / "yumi" / "yumi.xml"

# Collision bits of assets/yumi/yumi.xml: 1 body and cell, 2 right arm, 4 left arm.
CELL_CONTYPE, CELL_CONAFFINITY = 1, 7
# Polypropylene on 3D-printed PLA and on the gripper: a dry plastic contact.
PIECE_FRICTION = (0.6, 0.01, 0.0005)
# Rubber on polypropylene (sliding, torsional, rolling).
SEAT_FRICTION = (1.5, 0.05, 0.001)
# Stiff contacts on pieces and on every cell surface a piece rests on or is pressed on: a 4 ms
# critically damped spring reaching 0.99-0.999 impedance within 1 mm. With MuJoCo's defaults a 4 g
# piece sank 2-3 mm under 10 N of finger force; with these, 0.5 mm (shared/facts/physics.md).
STIFF_SOLREF = (0.004, 1.0)
STIFF_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
# Elliptic friction cones with impratio 10 stopped a held piece creeping out of the fingers
# (0.07 mm/s with the pyramidal default) at no measurable cost (physics.md).
IMPRATIO = 10.0
# Mechanisms' equalities (threads, press rack): stiff, or the coupling yields under the screwing torque.
COUPLING_SOLREF = (0.004, 1.0)
COUPLING_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
# Slide armature of a thread (kg): below it the coupled hinge/slide pair is too light to integrate
# stably at 2 ms (physics.md); hinge damping stands for the thread's friction (assumed).
THREAD_SLIDE_ARMATURE = 0.05
THREAD_TURN_DAMPING = 0.002
# A thread holds where it was left (it is self-locking): a little dry friction on its turn (N m).
THREAD_TURN_FRICTION = 0.01
# Rotor inertia of the turn (kg m²): a 1 g carrier alone spins up numerically when carried fast.
THREAD_TURN_ARMATURE = 2e-5
THREAD_SLIDE_FRICTION = 0.5  # N, along the thread
THREAD_CARRIER_MASS = 0.001
# Which piece presses into / onto which, per product (thesis table 4.1): (child, parent) warehouses.
SNAP_FITS = (
    ("filters", "large_caps"),      # Press_Filter
    ("vortexes", "filters"),        # Press_Vortex
    ("glasses", "feet"),            # Press_Glass
    ("labels", "manuals"),          # Manual_ready
    ("human_labels", "manuals"),    # Manual_ready by the human
)
# Which piece screws onto which piece's thread (Screw_C1, Screw_C2): (child, parent) warehouses.
THREADED = (("small_caps", "large_caps"), ("large_caps", "glasses"))
# Hand press: lever and ram masses (steel, assumed), return spring of the lever.
LEVER_MASS, KNOB_MASS, RAM_MASS = 0.15, 0.03, 0.2
# Height of the hand-off point over the caps support: room to turn the large cap over.
HANDOVER_HEIGHT = 0.4
LEVER_SPRING_NM_PER_RAD = 0.5
# Polypropylene on the press's polished steel bed (0.25, assumed; PP on steel is 0.2-0.3): the glass
# on its foot, drawn out from under the ram by a cup 125 mm above the bed, slides instead of tipping
# (it tips where friction x height exceeds the foot's 40 mm radius). A priority, so that the bed's
# value holds rather than the larger of the pair.
PRESS_BED_FRICTION = (0.25, 0.005, 0.0001)
LEVER_SPRING_PRELOAD_RAD = 1.0  # springref this far above the rest stop: 0.5 N m holds it up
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


def snap_name(cell: int, child: str, parent: str) -> str:
    """The weld equality of a press fit: `child` warehouse's piece of product `cell` on `parent`'s."""
    return f"snap_{cell}_{child}_{parent}"


def screw_name(cell: int, child: str, parent: str) -> str:
    """The weld equality that engages `child`'s piece on the thread of `parent`'s piece."""
    return f"screw_{cell}_{child}_{parent}"


def leash_name(cell: int) -> str:
    """The tendon from the small cap to the leash's end of the large cap of product `cell`."""
    return f"leash_{cell}"


def _static_geom(body: mujoco.MjsBody, name: str, kind: str, pos: object, size: object,
                 color: str, collides: bool = True, quat: object = (1.0, 0.0, 0.0, 0.0),
                 mass: float | None = None) -> None:
    geom = body.add_geom(
        name=name, type=GEOM_TYPES[kind], pos=[float(v) for v in pos], size=_padded(size),
        quat=[float(v) for v in quat], rgba=COLORS[color],
        contype=CELL_CONTYPE if collides else 0, conaffinity=CELL_CONAFFINITY if collides else 0,
        group=0 if collides else 1, solref=STIFF_SOLREF, solimp=STIFF_SOLIMP,
    )
    if mass is not None:
        geom.mass = mass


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
    # Where each pocket holds its piece (the piece's origin: its footprint centred in the pocket):
    # the frame `cell.<warehouse>` a piece is taken from or put back to.
    footprint = layout.pieces[warehouse.piece].footprint_center
    for cell, center in enumerate(warehouse.cell_centers(), start=1):
        body.add_site(name=f"warehouse_{warehouse.name}_cell_{cell}",
                      pos=[*(center - warehouse.center - footprint), plate_top])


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
        # Rubber-lined (a printed support would carry a rubber pad): the caps stay put while they
        # are pressed and screwed; dry plastic (0.6) let the screwing torque turn the large cap.
        body.geoms[-1].friction = SEAT_FRICTION
        body.add_site(name=f"caps_support_{name}", pos=[*seat, support.size[2] + 0.004])
    # Where an arm holds the large cap out, turned over, for the other to take it (Screw_C1).
    body.add_site(name="caps_support_handover", pos=[*support.large_cap_seat, support.size[2] + HANDOVER_HEIGHT])


def _add_hand_press(spec: mujoco.MjSpec, layout: Layout, movable: bool) -> None:
    """Base, column and head (static); a lever on a hinge at the head with the knob at its end; a
    ram on a vertical slide, geared to the lever (rack and pinion) by a joint equality."""
    press = layout.hand_press
    top = layout.table.top_height
    body = spec.worldbody.add_body(name="hand_press", pos=[*press.center, top])
    bx, by, bz = press.base_size
    _static_geom(body, "hand_press_base", "box", [0, 0, bz / 2], press.base_size / 2, "metal")
    body.geoms[-1].friction, body.geoms[-1].priority = PRESS_BED_FRICTION, 1
    column = 0.02
    column_x = bx / 2 - column
    _static_geom(body, "hand_press_column", "box", [column_x, 0, bz + press.column_height / 2],
                 [column, column, press.column_height / 2], "metal")
    head_z = bz + press.column_height - 0.03
    _static_geom(body, "hand_press_head", "box", [column_x / 2, 0, head_z], [column_x / 2 + column, 0.025, 0.03],
                 "metal")
    knob_z = press.knob_center(top)[2] - top
    # In the lever's own frame the knob is at -x; the frame is turned so that it reaches out at lever_yaw.
    knob = np.array([-press.lever_length, 0.0, 0.0])
    lever_angle = press.ram_travel / press.pinion_radius
    # The lever turns about its -y so that a positive angle takes the knob down.
    lever = body.add_body(name="hand_press_lever", pos=[0, 0, knob_z],
                          quat=_yaw_quat(np.radians(press.lever_yaw) - np.pi))
    if movable:
        lever.add_joint(name="hand_press_lever_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0],
                        range=[0, lever_angle], stiffness=LEVER_SPRING_NM_PER_RAD,
                        springref=-LEVER_SPRING_PRELOAD_RAD, damping=0.05, armature=0.001)
    # A capsule turned from z onto x, from the press axis to the knob.
    _static_geom(lever, "hand_press_lever_bar", "capsule", [knob[0] / 2, 0, 0],
                 [0.008, abs(knob[0]) / 2], "metal", quat=[np.sqrt(0.5), 0, np.sqrt(0.5), 0], mass=LEVER_MASS)
    _static_geom(lever, "hand_press_knob", "sphere", [knob[0], 0, 0], [press.knob_radius], "knob", mass=KNOB_MASS)
    # Where the arm pushes (the knob's top), and where a glass on its foot stands under the ram.
    lever.add_site(name="hand_press_knob", pos=[knob[0], 0, press.knob_radius])
    body.add_site(name="hand_press_bed", pos=[0, 0, bz])
    # Ram at rest: its plate 15 mm above the rim of a glass standing on a foot on the base.
    piece_stack = layout.pieces["foot"].height + layout.pieces["glass"].height
    ram_bottom = bz + piece_stack + press.ram_travel / 2
    ram = body.add_body(name="hand_press_ram", pos=[0, 0, ram_bottom])
    if movable:
        ram.add_joint(name="hand_press_ram_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, -1],
                      range=[0, press.ram_travel], damping=5.0)
    rod_length = head_z - ram_bottom
    _static_geom(ram, "hand_press_ram_rod", "cylinder", [0, 0, rod_length / 2], [0.012, rod_length / 2], "metal",
                 mass=RAM_MASS * 0.7)
    _static_geom(ram, "hand_press_ram_plate", "cylinder", [0, 0, 0.003], [0.04, 0.003], "metal", mass=RAM_MASS * 0.3)
    # The lever and the ram run inside the head; a static parent does not filter its children's contacts.
    for first, second in (("hand_press_lever", "hand_press_ram"), ("hand_press_lever", "hand_press"),
                          ("hand_press_ram", "hand_press")):
        spec.add_exclude(bodyname1=first, bodyname2=second)
    if not movable:
        return
    spec.add_equality(name="hand_press_rack", type=mujoco.mjtEq.mjEQ_JOINT, name1="hand_press_ram_slide",
                      name2="hand_press_lever_hinge", data=[0, press.pinion_radius] + [0.0] * 10,
                      solref=COUPLING_SOLREF, solimp=COUPLING_SOLIMP)


def _add_box(spec: mujoco.MjSpec, layout: Layout) -> None:
    box = layout.box
    body = spec.worldbody.add_body(name="box", pos=[*box.center, layout.table.top_height])
    sx, sy, sz = box.size
    w = box.wall
    _static_geom(body, "box_floor", "box", [0, 0, w / 2], [sx / 2, sy / 2, w / 2], "cardboard")
    # Frame `box.slot` of product k: the site box_slot_k.
    for k, (center, yaw) in enumerate(zip(box.slot_centers(), box.slot_yaws_deg()), start=1):
        body.add_site(name=f"box_slot_{k}", pos=[*(center - box.center), w], quat=_yaw_quat(np.radians(yaw)))
    for name, pos, size in (
        ("box_wall_front", [sx / 2 - w / 2, 0, sz / 2], [w / 2, sy / 2, sz / 2]),
        ("box_wall_back", [-sx / 2 + w / 2, 0, sz / 2], [w / 2, sy / 2, sz / 2]),
        ("box_wall_left", [0, sy / 2 - w / 2, sz / 2], [sx / 2 - w, w / 2, sz / 2]),
        ("box_wall_right", [0, -sy / 2 + w / 2, sz / 2], [sx / 2 - w, w / 2, sz / 2]),
    ):
        _static_geom(body, name, "box", pos, size, "cardboard")


def _z_onto(axis: np.ndarray) -> list[float]:
    """The quaternion that turns z onto the unit vector `axis` (about x when they are opposite)."""
    quaternion = np.zeros(4)
    mujoco.mju_quatZ2Vec(quaternion, np.asarray(axis, dtype=float))
    return quaternion.tolist()


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def _add_thread_carrier(piece: mujoco.MjsBody, name: str, thread: Thread) -> list[float]:
    """A light body on the thread's axis: a hinge and a slide along its z (into the piece),
    coupled by the pitch. At the slide's end its origin is at `thread.pos`. Returns its qpos (both 0)."""
    flip = [1.0, 0.0, 0.0, 0.0] if thread.inward > 0 else [0.0, 1.0, 0.0, 0.0]
    start = thread.pos - thread.inward * thread.travel * np.array([0.0, 0.0, 1.0])
    carrier = piece.add_body(name=name, pos=start.tolist(), quat=flip)
    # Its mass and inertia, as a non-colliding sphere (an MJCF export keeps a geom's mass).
    carrier.add_geom(name=f"{name}_inertia", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0],
                     mass=THREAD_CARRIER_MASS, contype=0, conaffinity=0, group=4)
    turns = 2 * np.pi * thread.turns
    carrier.add_joint(name=f"{name}_turn", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], range=[0, turns],
                      damping=THREAD_TURN_DAMPING, armature=THREAD_TURN_ARMATURE, frictionloss=THREAD_TURN_FRICTION)
    carrier.add_joint(name=f"{name}_advance", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                      range=[0, thread.travel], armature=THREAD_SLIDE_ARMATURE, frictionloss=THREAD_SLIDE_FRICTION)
    return [0.0, 0.0]


def _add_pieces(spec: mujoco.MjSpec, layout: Layout, free_pieces: bool) -> np.ndarray:
    """One piece per warehouse cell; returns their qpos (position, unit quaternion, thread carriers)
    when free."""
    qpos = []
    for placement in layout.piece_placements():
        body = spec.worldbody.add_body(name=placement.body, pos=placement.pos.tolist())
        if free_pieces:
            body.add_freejoint(name=f"{placement.body}_free")
            qpos.extend([*placement.pos, 1.0, 0.0, 0.0, 0.0])
        for index, geom in enumerate(placement.kind.geoms):
            body.add_geom(
                name=f"{placement.body}_geom_{index}", type=GEOM_TYPES[geom.type], size=_padded(geom.size),
                pos=geom.pos.tolist(), quat=_yaw_quat(geom.yaw), mass=geom.mass, rgba=placement.kind.rgba,
                contype=CELL_CONTYPE, conaffinity=CELL_CONAFFINITY, friction=PIECE_FRICTION,
                solref=STIFF_SOLREF, solimp=STIFF_SOLIMP,
            )
        for site, pos in placement.kind.sites.items():
            normal = placement.kind.site_normals.get(site, np.array([0.0, 0.0, 1.0]))
            body.add_site(name=f"{placement.body}_{site}", pos=pos.tolist(), quat=_z_onto(normal))
        thread = placement.kind.thread
        if free_pieces and thread is not None:
            qpos.extend(_add_thread_carrier(body, f"{placement.body}_{thread.name}", thread))
    return np.array(qpos)


def _piece_body(layout: Layout, warehouse: str, cell: int) -> str:
    return f"{warehouse}_{cell}_{layout.warehouses[warehouse].piece}"


def _add_attachments(spec: mujoco.MjSpec, layout: Layout) -> None:
    """Per product: inactive press-fit and thread welds, thread couplings, a slack leash tendon.
    cell/assembly.py switches them on when the physics says the parts went together."""
    # Weld data: anchor 0, relpose (set when it switches on), torquescale 1; without it the spec's
    # default data (a joint equality's polycoef 0 1 0 ...) would make the anchor (0, 1, 0).
    weld = dict(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY, active=False,
                data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], solref=STIFF_SOLREF, solimp=STIFF_SOLIMP)
    for cell in range(1, 7):
        for child, parent in SNAP_FITS:
            spec.add_equality(name=snap_name(cell, child, parent), name1=_piece_body(layout, child, cell),
                              name2=_piece_body(layout, parent, cell), **weld)
        for child, parent in THREADED:
            parent_body = _piece_body(layout, parent, cell)
            carrier = f"{parent_body}_{layout.pieces[layout.warehouses[parent].piece].thread.name}"
            thread = layout.pieces[layout.warehouses[parent].piece].thread
            spec.add_equality(name=f"{carrier}_coupling", type=mujoco.mjtEq.mjEQ_JOINT, name1=f"{carrier}_advance",
                              name2=f"{carrier}_turn", data=[0, thread.pitch / (2 * np.pi)] + [0.0] * 10,
                              solref=COUPLING_SOLREF, solimp=COUPLING_SOLIMP)
            spec.add_equality(name=screw_name(cell, child, parent), name1=_piece_body(layout, child, cell),
                              name2=carrier, **weld)
        # Slack until the leash is pressed on: range far beyond any distance in the cell.
        # The lower limit lies below any length: a zero-length tendon at its limit has no direction.
        tendon = spec.add_tendon(name=leash_name(cell), limited=True, range=[-1.0, 10.0], width=0.002,
                                 rgba=[0.1, 0.35, 0.75, 1], solref_limit=STIFF_SOLREF)
        tendon.wrap_site(f"{_piece_body(layout, 'small_caps', cell)}_leash_seat")
        tendon.wrap_site(f"{_piece_body(layout, 'large_caps', cell)}_leash_end")


HUMAN_HAND_BODY = "human_hand"
HUMAN_GRIP_WELD = "human_grip"


def _add_human_hand(spec: mujoco.MjSpec) -> None:
    """The human's hand (cell/human.py): a mocap body, no collision, and the weld by which it holds
    one piece at a time (its second body is retargeted to that piece; the table stands in)."""
    hand = spec.worldbody.add_body(name=HUMAN_HAND_BODY, mocap=True, pos=[0.9, 0.0, 1.2])
    hand.add_geom(name="human_hand_marker", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.025, 0, 0],
                  rgba=[0.95, 0.75, 0.6, 0.6], contype=0, conaffinity=0, group=1)
    spec.add_equality(name=HUMAN_GRIP_WELD, type=mujoco.mjtEq.mjEQ_WELD, name1=HUMAN_HAND_BODY, name2="table",
                      objtype=mujoco.mjtObj.mjOBJ_BODY, active=False, solref=[0.005, 1.0],
                      data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def build_scene_spec(layout: Layout, free_pieces: bool = True) -> mujoco.MjSpec:
    """The cell: the robot file on the table, the static elements and the pieces.

    With free_pieces=False the pieces, the threads and the press's lever and ram are welded where
    they stand: the same geometry with only the robot's degrees of freedom, which is what inverse
    kinematics needs.
    """
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    spec.modelname = "yumi_cell"
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    # Resting pieces sleep (their trees skip the solver) and wake when anything touches them:
    # about ten times the speed of the cell at rest (physics.md).
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    robot_keys = {key.name: np.array(key.qpos) for key in spec.keys}
    spec.body("yumi_body").pos = [*layout.robot_base, layout.table.top_height]
    _add_surroundings(spec)
    _add_table(spec, layout)
    for warehouse in layout.warehouses.values():
        _add_warehouse(spec, layout, warehouse)
    _add_caps_support(spec, layout)
    _add_hand_press(spec, layout, movable=free_pieces)
    _add_box(spec, layout)
    piece_qpos = _add_pieces(spec, layout, free_pieces)
    if free_pieces:
        _add_attachments(spec, layout)
        _add_human_hand(spec)
    # qpos follows the tree: the robot's joints, the press's lever and ram (at rest), the pieces.
    for key in spec.keys:
        key.qpos = np.concatenate([robot_keys[key.name], [0.0, 0.0] if free_pieces else [], piece_qpos])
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
