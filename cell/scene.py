"""The assembly cell as a MuJoCo scene, composed with MjSpec from the robot file, the cell and a
product: the table, the product's warehouses, fixtures and pieces, the box, the attachments of
every product (inactive until the physics switches them on) and the human's hands."""

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from cell.layout import (
    CELL_HALF_EXTENT,
    fixture_copy_name,
    POCKET_WALL_HEIGHT,
    POCKET_WALL_THICKNESS,
    WAREHOUSE_PLATE_THICKNESS,
    Fixture,
    Layout,
    LayoutError,
    PressFit,
    ThreadSpec,
    Warehouse,
    default_layout,
    top_bodies,
)

ROBOT_XML = Path(__file__).resolve().parents[1] / "assets" / "yumi" / "yumi.xml"

# Collision bits of assets/yumi/yumi.xml: 1 body and cell, 2 right arm, 4 left arm.
CELL_CONTYPE, CELL_CONAFFINITY = 1, 7
# Polypropylene on 3D-printed PLA and on the gripper: a dry plastic contact.
PIECE_FRICTION = (0.6, 0.01, 0.0005)
# Stiff contacts on pieces and on every cell surface a piece rests on or is pressed on: a 4 ms
# critically damped spring reaching 0.99-0.999 impedance within 1 mm. With MuJoCo's defaults a 4 g
# piece sank 2-3 mm under 10 N of finger force; with these, 0.5 mm (shared/facts/physics.md).
STIFF_SOLREF = (0.004, 1.0)
STIFF_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
# Elliptic friction cones with impratio 10 stopped a held piece creeping out of the fingers
# (0.07 mm/s with the pyramidal default) at no measurable cost (physics.md).
IMPRATIO = 10.0
# Mechanisms' equalities (threads): stiff, or the coupling yields under the screwing torque.
COUPLING_SOLREF = (0.004, 1.0)
COUPLING_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
# Slide armature of a thread (kg): below it the coupled hinge/slide pair is too light to integrate
# stably at 2 ms (physics.md); hinge damping stands for the thread's friction (assumed).
THREAD_SLIDE_ARMATURE = 0.05
THREAD_TURN_DAMPING = 0.002
# A thread holds where it was left (it is self-locking): a little dry friction on its turn (N m),
# as stiff as the contacts: with MuJoCo's default friction reference (0.02 s) a 2 N pull along the
# thread (a shaker hung from its cap) backed it out 0.5 % of its travel a second.
THREAD_TURN_FRICTION = 0.01
THREAD_FRICTION_SOLREF = STIFF_SOLREF
# Rotor inertia of the turn (kg m²): a 1 g carrier alone spins up numerically when carried fast.
THREAD_TURN_ARMATURE = 2e-5
THREAD_SLIDE_FRICTION = 0.5  # N, along the thread
THREAD_CARRIER_MASS = 0.001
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
    "cardboard": (0.7, 0.55, 0.35, 1.0),
    "human_area": (0.3, 0.5, 0.9, 0.25),
}


def _padded(values: object) -> list[float]:
    """MjSpec sizes are always three numbers."""
    size = [float(v) for v in np.atleast_1d(values)]
    return size + [0.0] * (3 - len(size))


def _static_geom(body: mujoco.MjsBody, name: str, kind: str, pos: object, size: object,
                 color: str | tuple[float, ...], collides: bool = True) -> mujoco.MjsGeom:
    """A geom of the cell (`color`: a name of COLORS, or an rgba): collision bit 1 and the stiff
    contacts of every surface a piece rests on or is pressed on."""
    return body.add_geom(
        name=name, type=GEOM_TYPES[kind], pos=[float(v) for v in pos], size=_padded(size),
        rgba=COLORS[color] if isinstance(color, str) else list(color),
        contype=CELL_CONTYPE if collides else 0, conaffinity=CELL_CONAFFINITY if collides else 0,
        group=0 if collides else 1, solref=STIFF_SOLREF, solimp=STIFF_SOLIMP,
    )


# The cell's own bodies (and their geoms' name prefixes), from the cell file.
CELL_ELEMENTS = ("table", "box", "human_area", "floor")


def _add_surroundings(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(name="overhead", pos=[0.4, 0.0, 3.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[CELL_HALF_EXTENT, CELL_HALF_EXTENT, 0.05],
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
    """A printed plate with a grid of low walls forming its pockets."""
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


def _add_fixture(spec: mujoco.MjSpec, layout: Layout, fixture: Fixture, movable: bool) -> None:
    """A fixture on the table at each of its centres (`_add_fixture_copy`)."""
    for copy, center in enumerate(fixture.centers, start=1):
        _add_fixture_copy(spec, layout, fixture, fixture_copy_name(fixture.name, copy), center, movable)


def _add_fixture_copy(spec: mujoco.MjSpec, layout: Layout, fixture: Fixture, name: str, center: np.ndarray,
                      movable: bool) -> None:
    """One copy of a fixture, named `name`, on the table at `center`: its primitives and sites on a
    body of that name, or its MJCF file's top body attached with every name prefixed `<name>_`.
    Without `movable` its joints and their couplings are left out (welded where they stand, as the
    inverse kinematics needs)."""
    position = [*center, layout.table.top_height]
    if fixture.mjcf is None:
        body = spec.worldbody.add_body(name=name, pos=position)
        for geom in fixture.geoms:
            added = _static_geom(body, f"{name}_{geom.name}", geom.type, geom.pos, geom.size, geom.rgba)
            if geom.friction is not None:
                added.friction = geom.friction
        for site, pos in fixture.sites.items():
            body.add_site(name=f"{name}_{site}", pos=pos.tolist())
        return
    child = mujoco.MjSpec.from_file(str(fixture.mjcf))
    attached = spec.worldbody.add_frame(pos=position).attach_body(top_bodies(child)[0], f"{name}_", "")
    if movable:
        return
    joints = {joint.name for joint in attached.find_all(mujoco.mjtObj.mjOBJ_JOINT)}
    for equality in list(spec.equalities):
        if equality.type == mujoco.mjtEq.mjEQ_JOINT and {equality.name1, equality.name2} & joints:
            spec.delete(equality)
    for joint in attached.find_all(mujoco.mjtObj.mjOBJ_JOINT):
        spec.delete(joint)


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


def _add_thread_carrier(piece: mujoco.MjsBody, name: str, thread: ThreadSpec) -> None:
    """A light body on the thread's axis: a hinge and a slide along its z (into the piece),
    coupled by the pitch. At the slide's end its origin is at `thread.pos`."""
    flip = [1.0, 0.0, 0.0, 0.0] if thread.inward > 0 else [0.0, 1.0, 0.0, 0.0]
    start = thread.pos - thread.inward * thread.travel * np.array([0.0, 0.0, 1.0])
    carrier = piece.add_body(name=name, pos=start.tolist(), quat=flip)
    # Its mass and inertia, as a non-colliding sphere (an MJCF export keeps a geom's mass).
    carrier.add_geom(name=f"{name}_inertia", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0],
                     mass=THREAD_CARRIER_MASS, contype=0, conaffinity=0, group=4)
    turns = 2 * np.pi * thread.turns
    carrier.add_joint(name=f"{name}_turn", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], range=[0, turns],
                      damping=THREAD_TURN_DAMPING, armature=THREAD_TURN_ARMATURE, frictionloss=THREAD_TURN_FRICTION,
                      solref_friction=THREAD_FRICTION_SOLREF)
    carrier.add_joint(name=f"{name}_advance", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                      range=[0, thread.travel], armature=THREAD_SLIDE_ARMATURE, frictionloss=THREAD_SLIDE_FRICTION,
                      solref_friction=THREAD_FRICTION_SOLREF)


def _add_pieces(spec: mujoco.MjSpec, layout: Layout, free_pieces: bool) -> None:
    """One piece per warehouse cell, at rest in its pocket (the free joint's qpos0), with a carrier
    for each of its threads when free."""
    for placement in layout.piece_placements():
        body = spec.worldbody.add_body(name=placement.body, pos=placement.pos.tolist())
        if free_pieces:
            body.add_freejoint(name=f"{placement.body}_free")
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
        for thread in layout.threads if free_pieces else ():
            if thread.parent == placement.kind.name:
                _add_thread_carrier(body, thread_carrier(placement.body, thread), thread)


def piece_bodies_of(layout: Layout, kind: str, product: int) -> list[str]:
    """The bodies of product `product`'s pieces of a kind: one per warehouse holding it."""
    return [f"{w.name}_{product}_{kind}" for w in layout.warehouses.values() if w.piece == kind]


@dataclass(frozen=True)
class FitWeld:
    """The inactive weld of a press fit (`fit`) between two bodies of one product: `child` snaps onto
    `parent` at the parent's `site`."""

    product: int
    eq: str
    child: str
    parent: str
    site: str
    fit: PressFit


@dataclass(frozen=True)
class ThreadWeld:
    """The inactive weld that engages `child` on a thread's `carrier` (a body of the threaded piece),
    its face's point `mating_point` (child frame) meeting the carrier's origin, its z along
    (`axis_sign` +1) or against the carrier's; `coupling` ties the carrier's turn to its advance."""

    product: int
    eq: str
    coupling: str
    child: str
    carrier: str
    mating_point: np.ndarray
    axis_sign: float
    pitch: float


@dataclass(frozen=True)
class TetherTendon:
    """The slack tendon of a tether from `source` body (at `source_site`) to `target` body."""

    product: int
    tendon: str
    source: str
    target: str
    source_site: str
    target_site: str
    rgba: tuple[float, float, float, float]
    force: float
    slack: float


@dataclass(frozen=True)
class Attachments:
    """Every attachment of every product of the cell, by the names the scene gives them."""

    fits: tuple[FitWeld, ...]
    threads: tuple[ThreadWeld, ...]
    tethers: tuple[TetherTendon, ...]


def thread_carrier(body: str, thread: ThreadSpec) -> str:
    """The carrier body of a thread on a piece body."""
    return f"{body}_{thread.name}"


def scene_attachments(layout: Layout) -> Attachments:
    """The attachments the layout declares, for each product (one per pair of its piece bodies)."""
    fits, threads, tethers = [], [], []
    for product in range(1, layout.max_products + 1):
        for fit in layout.press_fits:
            for child in piece_bodies_of(layout, fit.child, product):
                for parent in piece_bodies_of(layout, fit.parent, product):
                    fits.append(FitWeld(product, f"fit_{child}_{parent}", child, parent, f"{parent}_{fit.site}", fit))
        for thread in layout.threads:
            for parent in piece_bodies_of(layout, thread.parent, product):
                carrier = thread_carrier(parent, thread)
                for child in piece_bodies_of(layout, thread.child, product):
                    threads.append(ThreadWeld(product, f"screw_{child}_{carrier}", f"{carrier}_coupling", child, carrier,
                                              thread.child_face, 1.0 if thread.child_along else -1.0, thread.pitch))
        for tether in layout.tethers:
            for source in piece_bodies_of(layout, tether.source, product):
                for target in piece_bodies_of(layout, tether.target, product):
                    tethers.append(TetherTendon(product, f"{tether.name}_{source}_{target}", source, target,
                                                f"{source}_{tether.source_site}", f"{target}_{tether.target_site}",
                                                layout.pieces[tether.target].rgba, tether.force, tether.slack))
    return Attachments(tuple(fits), tuple(threads), tuple(tethers))


def _add_attachments(spec: mujoco.MjSpec, attachments: Attachments) -> None:
    """Inactive press-fit and thread welds, thread couplings and slack tether tendons, product after
    product; cell/assembly.py switches them on when the physics says the parts went together."""
    # Weld data: anchor 0, relpose (set when it switches on), torquescale 1; without it the spec's
    # default data (a joint equality's polycoef 0 1 0 ...) would make the anchor (0, 1, 0).
    weld = dict(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY, active=False,
                data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], solref=STIFF_SOLREF, solimp=STIFF_SOLIMP)
    coupled: set[str] = set()
    for product in sorted({a.product for a in (*attachments.fits, *attachments.threads)}):
        for fit in (f for f in attachments.fits if f.product == product):
            spec.add_equality(name=fit.eq, name1=fit.child, name2=fit.parent, **weld)
        for thread in (t for t in attachments.threads if t.product == product):
            if thread.coupling not in coupled:  # one coupling per carrier, whatever screws onto it
                coupled.add(thread.coupling)
                # The turn follows the advance, not the other way round: MuJoCo softens a joint
                # coupling by its joints' inverse inertias without the pitch, so with the light turn
                # as its second joint the advance gave 1.6 mm under a 2 N pull; this way, 4 nm.
                spec.add_equality(name=thread.coupling, type=mujoco.mjtEq.mjEQ_JOINT,
                                  name1=f"{thread.carrier}_turn", name2=f"{thread.carrier}_advance",
                                  data=[0, 2 * np.pi / thread.pitch] + [0.0] * 10,
                                  solref=COUPLING_SOLREF, solimp=COUPLING_SOLIMP)
            spec.add_equality(name=thread.eq, name1=thread.child, name2=thread.carrier, **weld)
    for tether in attachments.tethers:
        # Slack until pressed on: range far beyond any distance in the cell. The lower limit lies
        # below any length: a zero-length tendon at its limit has no direction.
        tendon = spec.add_tendon(name=tether.tendon, limited=True, range=[-1.0, 10.0], width=0.002,
                                 rgba=list(tether.rgba), solref_limit=STIFF_SOLREF)
        tendon.wrap_site(tether.source_site)
        tendon.wrap_site(tether.target_site)


def human_hand(index: int) -> tuple[str, str]:
    """The mocap body and the grip weld of human hand `index` (1, 2, ...)."""
    return f"human_hand_{index}", f"human_grip_{index}"


def _add_human_hand(spec: mujoco.MjSpec, index: int) -> None:
    """A human's hand (cell/human.py): a mocap body, no collision, and the weld by which it holds
    one piece at a time (its second body is retargeted to that piece; the table stands in)."""
    body, grip = human_hand(index)
    hand = spec.worldbody.add_body(name=body, mocap=True, pos=[0.9, 0.0, 1.2])
    hand.add_geom(name=f"{body}_marker", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.025, 0, 0],
                  rgba=[0.95, 0.75, 0.6, 0.6], contype=0, conaffinity=0, group=1)
    spec.add_equality(name=grip, type=mujoco.mjtEq.mjEQ_WELD, name1=body, name2="table",
                      objtype=mujoco.mjtObj.mjOBJ_BODY, active=False, solref=[0.005, 1.0],
                      data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def build_scene_spec(layout: Layout, free_pieces: bool = True, human_hands: int = 1) -> mujoco.MjSpec:
    """The cell: the robot file on the table, the product's warehouses, fixtures and pieces, the
    box, the attachments and `human_hands` hands (one per human of the workflow).

    With free_pieces=False the pieces, the threads and the fixtures' joints are welded where they
    stand: the same geometry with only the robot's degrees of freedom, which is what inverse
    kinematics needs. The robot's keyframes give its joints; the rest starts at rest where the
    scene puts it (MuJoCo fills a keyframe's missing qpos from qpos0).
    """
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    try:
        _compose(spec, layout, free_pieces, human_hands)
    except ValueError as error:  # a name the product gives twice, after prefixing (MjSpec refuses it)
        raise _refusal(layout, error, spec) from None
    return spec


# Iterations of the convex collision detection: MuJoCo's 35 ran out in learning in the cell
# ("EPA: out of memory for horizon edges ... set ccd_iterations to at least 36", a tall glass
# meeting a cap's rim), and 64 did in Q-learning's WIPs there ("at least 68"). More also refine
# a few contacts that 64 cut short (calibration's left-arm Place_inBox: 5.063 s at 64, 5.080 s).
CCD_ITERATIONS = 128


def _compose(spec: mujoco.MjSpec, layout: Layout, free_pieces: bool, human_hands: int) -> None:
    """The cell and the product on the robot file's spec (build_scene_spec)."""
    spec.modelname = "yumi_cell"
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    # Resting pieces sleep (their trees skip the solver) and wake when anything touches them:
    # about ten times the speed of the cell at rest (physics.md).
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.option.ccd_iterations = CCD_ITERATIONS
    spec.body("yumi_body").pos = [*layout.robot_base, layout.table.top_height]
    _add_surroundings(spec)
    _add_table(spec, layout)
    for warehouse in layout.warehouses.values():
        _add_warehouse(spec, layout, warehouse)
    for fixture in layout.fixtures.values():
        _add_fixture(spec, layout, fixture, movable=free_pieces)
    _add_box(spec, layout)
    _add_pieces(spec, layout, free_pieces)
    if free_pieces:
        _add_attachments(spec, scene_attachments(layout))
        for index in range(1, human_hands + 1):
            _add_human_hand(spec, index)


def _refusal(layout: Layout, error: ValueError, spec: mujoco.MjSpec) -> LayoutError:
    """MuJoCo's refusal of the scene as the one-line error of the file at fault: the robot file is
    fixed, so the cell file for the table's elements and the product file for everything else,
    naming the element MuJoCo names."""
    message = str(error).removeprefix("Error: ")
    found = re.search(r"Element name '([^']*)', id (\d+)", message)
    repeated = re.search(r"repeated name '([^']*)'", message)
    element = "scene"
    if found and found.group(1):
        element = f"scene element {found.group(1)}"
    elif found and message.splitlines()[0].endswith("in geom"):
        geom = spec.geoms[int(found.group(2))]  # unnamed: say whose geom it is
        element = f"scene geom {found.group(2)} of body {geom.parent.name}"
    elif repeated:  # the robot's and the cell's names come first: the product repeats one
        return LayoutError(layout.path, f"scene element {repeated.group(1)}",
                           f"MuJoCo refuses the scene: {message.splitlines()[0]} (a name given twice, or one "
                           "of the robot's or the cell's)")
    # The table, the box and the human's area are the cell's; everything else the product's.
    path = layout.cell_path if element.split()[-1].startswith(CELL_ELEMENTS) else layout.path
    return LayoutError(path, element, f"MuJoCo refuses the scene: {message.splitlines()[0]}")


# A compiled cell reaches no further than this from its centre (MuJoCo's statistic; the shaker's
# cell: 2.3 m). load_layout bounds every position and size; this is the last net for what it
# cannot see (a fixture's mesh), as MuJoCo steps a model of infinite extent into a crash.
MAX_MODEL_EXTENT = 4 * CELL_HALF_EXTENT


# Collision bits a scene's geoms may use: CellSim's path checks shift them by this many (cell/simulation.py).
COLLISION_BITS = 16


def compile_scene_spec(spec: mujoco.MjSpec, layout: Layout) -> mujoco.MjModel:
    """Compile the cell built from `layout`.

    load_layout refuses what MuJoCo is known to reject or to crash on; should MuJoCo still refuse
    the scene, or compile it to one beyond the cell's extent, the error names the product file (the
    cell file for the table's elements) and the element.
    """
    try:
        model = spec.compile()
    except ValueError as error:
        raise _refusal(layout, error, spec) from None
    reach = np.concatenate([[model.stat.extent], model.geom_rbound, np.abs(model.body_pos).ravel(),
                            np.abs(model.geom_pos).ravel()])
    if not np.all(np.isfinite(reach) & (reach <= MAX_MODEL_EXTENT)):
        far = (np.abs(model.geom_pos).max(axis=1) + model.geom_rbound
               + np.abs(model.body_pos[model.geom_bodyid]).max(axis=1))
        raise _geom_refusal(layout, model, int(np.argmax(np.nan_to_num(far, nan=np.inf))),
                            f"the scene reaches beyond {MAX_MODEL_EXTENT:g} m (the cell is "
                            f"{2 * CELL_HALF_EXTENT:g} m across): a size or position out of bounds")
    wide = np.flatnonzero((model.geom_contype | model.geom_conaffinity) >= 1 << COLLISION_BITS)
    if len(wide):
        raise _geom_refusal(layout, model, int(wide[0]), f"contype and conaffinity must be below "
                            f"2^{COLLISION_BITS} (the planner's collision checks use the bits above)")
    return model


def _geom_refusal(layout: Layout, model: mujoco.MjModel, geom: int, message: str) -> LayoutError:
    """The error of a compiled scene's geom, naming the file it came from (the cell file for the
    table's elements) and the geom."""
    body = model.body(model.geom_bodyid[geom]).name
    return LayoutError(layout.cell_path if body.startswith(CELL_ELEMENTS) else layout.path,
                       f"scene geom {model.geom(geom).name or geom} of body {body}", message)


def compile_scene(layout: Layout | None = None, free_pieces: bool = True) -> mujoco.MjModel:
    """Compile the cell of `layout` (the default product's when None)."""
    layout = layout or default_layout()
    return compile_scene_spec(build_scene_spec(layout, free_pieces), layout)
