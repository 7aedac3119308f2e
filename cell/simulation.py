"""The simulated cell at work: the MuJoCo model and data, its arms, the attachments, and queries on
the simulated state (pieces of a product, named frames, contact forces) that skills and checks use."""

import copy
import time
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cell.agents import CellAgents
from cell.arm import Arm
from cell.assembly import Assembly, AssemblyState, add_attachment_sensors, history_index, switch_shown
from cell.layout import CELL_FRAME, Layout, PiecePlacement, fixture_copy_name
from cell.motion import CONTROL_SUBSTEPS_NUMERIC, ArmIK, arm_limits
from cell.reach import COLLISION_CLEARANCE_M, SIDE, arm_joint_names, subtree_bodies
from cell.recorder import PoseRecorder
from cell.scene import COLLISION_BITS, build_scene_spec, compile_scene_spec, human_hand, scene_attachments, thread_carrier

if TYPE_CHECKING:  # cell/video.py needs an OpenGL context: imported only where a video is made
    from cell.video import SubActionPictures, VideoRecorder

# Room a planned arm move keeps to everything it must not touch (m): the clearance the reach check of
# issue 4 holds its IK solutions to.
PLANNING_CLEARANCE = COLLISION_CLEARANCE_M
# A piece this near another (m) rests on it.
RESTING_GAP = 0.001
# Bodies an arm may touch during one sub-action that its watch sensors can tell apart: its pieces,
# what they are attached to, the frames it works on. In the bundled products a sub-action of an
# unassembled product touches at most 4 (measured on the shaker), an assembled product's attached
# pieces add to that. More raises (`watch`).
WATCH_SLOTS = 12
_FOUND = 1  # the contact sensor's `found` field (mjtConDataField bit 0): matching contacts


def _add_watch_sensors(spec: mujoco.MjSpec, substeps: int) -> None:
    """Per arm, contact sensors that count, in every physics step of a control period (their history
    of `substeps` samples), the arm's contacts with anything (`watch_<side>_all`), within itself
    (`_self`), with the other arm (`_arm`) and with each body it may touch (`_slot_<k>`, aimed per
    sub-action by `CellSim.watch`; a slot not aimed is not read); and the arm's joint positions in
    every step (`watch_<side>_q<k>`). The contacts are those of each step's collision detection,
    the ones the solver gets: a contact of a single step is counted in that step's sample."""
    for side in ("right", "left"):
        root = f"yumi_link_1_{SIDE[side]}"

        def contact(name: str, reftype: mujoco.mjtObj = mujoco.mjtObj.mjOBJ_UNKNOWN, refname: str = "") -> None:
            spec.add_sensor(name=f"watch_{side}_{name}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=root, reftype=reftype, refname=refname,
                            intprm=[_FOUND, 0, 1], nsample=substeps)

        contact("all")
        contact("self", mujoco.mjtObj.mjOBJ_XBODY, root)
        contact("arm", mujoco.mjtObj.mjOBJ_XBODY, f"yumi_link_1_{SIDE['left' if side == 'right' else 'right']}")
        for slot in range(WATCH_SLOTS):
            contact(f"slot_{slot}", mujoco.mjtObj.mjOBJ_BODY, "world")
        for k, joint in enumerate(arm_joint_names(side)):
            spec.add_sensor(name=f"watch_{side}_q{k}", type=mujoco.mjtSensor.mjSENS_JOINTPOS,
                            objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=joint, nsample=substeps)


class Hit(str):
    """A contact found along a path, as `geom - geom`, with the two bodies it is between."""

    bodies: tuple[int, int]

    def __new__(cls, text: str, bodies: tuple[int, int]) -> "Hit":
        hit = super().__new__(cls, text)
        hit.bodies = bodies
        return hit


def is_free(model: mujoco.MjModel, body: int) -> bool:
    """Whether `body` moves on a free joint of its own (a loose piece, not one welded or fixed)."""
    return bool(model.body_jntnum[body]) and model.jnt_type[model.body_jntadr[body]] == mujoco.mjtJoint.mjJNT_FREE


def relative_pose(data: mujoco.MjData, frame: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Pose of `body` in the frame of body `frame` (position, quaternion)."""
    inverse_p, inverse_q = np.zeros(3), np.zeros(4)
    mujoco.mju_negPose(inverse_p, inverse_q, data.xpos[frame], data.xquat[frame])
    position, quaternion = np.zeros(3), np.zeros(4)
    mujoco.mju_mulPose(position, quaternion, inverse_p, inverse_q, data.xpos[body], data.xquat[body])
    return position, quaternion


def place_relative(data: mujoco.MjData, frame: int, position: np.ndarray, quaternion: np.ndarray,
           free_qpos: np.ndarray) -> None:
    """Write into a free joint's qpos the pose that is (position, quaternion) in body `frame`."""
    mujoco.mju_mulPose(free_qpos[:3], free_qpos[3:7], data.xpos[frame], data.xquat[frame], position, quaternion)


@dataclass(frozen=True)
class CellState:
    """Everything the simulation goes on from at one instant: the physics, the attachments, the
    collision bits the human's carry switches off, what the hands hold and the arms' last references."""

    data: mujoco.MjData
    assembly: AssemblyState
    collision_bits: tuple[np.ndarray, np.ndarray]
    holding: dict[str, int | None]
    busy: dict[str, bool]
    presented: dict[str, int | None]
    arm_references: dict[str, np.ndarray]


class CellSim:
    """One simulation of the cell with one product (`layout`) and the sub-agents of its workflow
    (`agents`): reset to `home` with every piece in its warehouse cell."""

    def __init__(self, layout: Layout, agents: CellAgents, control_substeps: int | None = None) -> None:
        # The cell file's control period (assets/cell/cell.toml [control]) unless a test asks for another.
        control_substeps = control_substeps or layout.control_substeps
        self.layout, self.agents = layout, agents
        self.spec = build_scene_spec(layout, human_hands=agents.hands)
        # The control period travels with the model: the controllers and the human read it there.
        self.spec.add_numeric(name=CONTROL_SUBSTEPS_NUMERIC, data=[control_substeps])
        self.control_substeps = control_substeps
        _add_watch_sensors(self.spec, control_substeps)
        add_attachment_sensors(self.spec, scene_attachments(layout), control_substeps)
        self.model = compile_scene_spec(self.spec, layout)
        self.data = mujoco.MjData(self.model)
        self.arms = {side: Arm.of(self.model, side) for side in ("right", "left")}
        self.ik = ArmIK(compile_scene_spec(build_scene_spec(layout, free_pieces=False), layout))
        self.limits = {side: arm_limits(self.model, side) for side in self.arms}
        self.assembly = Assembly(self.model, scene_attachments(layout))
        self.recorder: PoseRecorder | None = None
        # Videos and pictures being made of the run (cell/video.py: `log(data)`, `follow(executions)`).
        self.cameras: list["VideoRecorder | SubActionPictures"] = []
        self._home = self.model.key("home").id
        # Per arm, the history indices (sensor, sample) of its watch: one gather a tick. The contact
        # counts' rows: anything, within itself, the other arm, then the slots that `watch` aims.
        found = (lambda name: history_index(self.model, self.model.sensor(name).id)[:, 0])
        self._watch_slots = {side: np.array([self.model.sensor(f"watch_{side}_slot_{k}").id
                                             for k in range(WATCH_SLOTS)]) for side in self.arms}
        self._watch_counts = {side: np.array([found(f"watch_{side}_{name}") for name in
                                              ("all", "self", "arm", *(f"slot_{k}" for k in range(WATCH_SLOTS)))])
                              for side in self.arms}
        self._watch_rows = {side: 3 for side in self.arms}  # rows in use: no slot aimed yet
        # The arm's contacts outside it and its slots: anything, less within itself, less the slots
        # (the other arm is outside too: its row counts nothing).
        self._watch_weights = np.array([1.0, -1.0, 0.0] + [-1.0] * WATCH_SLOTS)
        self._watch_q = {side: np.array([found(f"watch_{side}_q{k}") for k in range(7)]).T for side in self.arms}
        self._watch_q_range = {side: (np.broadcast_to(arm.joint_range[:, 0], self._watch_q[side].shape),
                                      np.broadcast_to(arm.joint_range[:, 1], self._watch_q[side].shape))
                               for side, arm in self.arms.items()}
        # Both arms' watch at once, for the tick that shows nothing (nearly every one): one gather of
        # their counts and joints, one linear map, one comparison with each check's threshold.
        self._watch_gather = np.concatenate([np.concatenate([self._watch_counts[side].ravel(),
                                                             self._watch_q[side].ravel()]) for side in self.arms])
        self._watch_threshold = np.concatenate([np.concatenate([
            np.zeros(self._watch_counts[side].shape[1]),
            self._watch_q_range[side][1].ravel(), -self._watch_q_range[side][0].ravel()]) for side in self.arms])
        self._watch_map = np.zeros((len(self._watch_threshold), len(self._watch_gather)))
        self._aim_watch_map()
        # `quiet`'s one gather: the watch's, then the assembly's (while its indices are the same).
        self._quiet_of: tuple[np.ndarray, np.ndarray] | None = None
        self._quiet_gather, self._quiet_split = self._watch_gather, (0, 0)
        self.robot_bodies = frozenset(subtree_bodies(self.model, "yumi_body"))
        # Obstacles of a planned arm motion: everything fixed to the world (the cell, the robot's
        # body), the fixtures' moving parts (a press's lever), and the robot's arms.
        self._obstacle = (self.model.body_weldid == 0)
        fixture_bodies = set().union(*(subtree_bodies(self.model, f.body_of(copy)) for f in layout.fixtures.values()
                                       for copy in range(1, len(f.centers) + 1)))
        for body in self.robot_bodies | fixture_bodies:
            self._obstacle[body] = True
        # Planned moves are checked on a copy of the model (`path_collision`).
        self._check_model = copy.deepcopy(self.model)
        self._robot_geoms = np.isin(self.model.geom_bodyid, list(self.robot_bodies))
        self._scratch = mujoco.MjData(self._check_model)
        self._masks: dict[frozenset[int], np.ndarray] = {}
        self._pieces = {self.model.body(p.body).id for p in self.placements}
        # The piece in each hand (set by the arms' skills), for the hand-offs of bimanual sub-actions.
        self.holding: dict[str, int | None] = {}
        # Whether each arm is still doing its steps (a hand-off may wait for the other to be done),
        # and the piece it holds out for the other to take.
        self.busy: dict[str, bool] = {}
        self.presented: dict[str, int | None] = {}
        # Which copy (1, 2, ...) of a fixture each product uses, by (product, fixture): the playback
        # of several products at once assigns them; the first otherwise.
        self.fixture_copy: dict[tuple[int, str], int] = {}
        # Wall time spent in MuJoCo's step (the physics alone), for benchmarks.
        self.physics_seconds = 0.0
        # Which state of the simulation (counted by steps and forwards) the contacts were read in.
        self._state, self._contacts_of = 0, -1
        self._no_contacts = (np.zeros(0, dtype=int), np.zeros((0, 2), dtype=int), np.zeros((0, 2), dtype=int))
        self._contact_cache = self._no_contacts
        # The collision bits as built (the human's carry switches a carried piece's off for a while).
        self._collision_bits = (self.model.geom_contype.copy(), self.model.geom_conaffinity.copy())
        self.reset()

    def reset(self) -> None:
        self.assembly.reset()
        self.model.geom_contype[:], self.model.geom_conaffinity[:] = self._collision_bits
        self.holding.clear()
        self.busy.clear()
        self.presented.clear()
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._home)
        self.forward()
        for arm in self.arms.values():
            arm.q_ref = arm.q(self.data)
            arm.at_rest()

    def save(self) -> CellState:
        """The state now; `restore` goes back to it, and the simulation then goes on exactly as it
        would have from here."""
        return CellState(copy.copy(self.data), self.assembly.save(),
                         (self.model.geom_contype.copy(), self.model.geom_conaffinity.copy()), dict(self.holding),
                         dict(self.busy), dict(self.presented),
                         {side: arm.q_ref.copy() for side, arm in self.arms.items()})

    def restore(self, state: CellState) -> None:
        mujoco.mj_copyData(self.data, self.model, state.data)
        self.assembly.restore(state.assembly)
        self.model.geom_contype[:], self.model.geom_conaffinity[:] = state.collision_bits
        for mine, saved in ((self.holding, state.holding), (self.busy, state.busy),
                            (self.presented, state.presented)):
            mine.clear()
            mine.update(saved)
        for side, arm in self.arms.items():
            arm.q_ref = state.arm_references[side].copy()
            arm.at_rest()
        self._state += 1  # the contacts read before are not this state's

    def forward(self) -> None:
        """mj_forward after the state was set by hand (a reset, pieces moved): contacts anew."""
        mujoco.mj_forward(self.model, self.data)
        self._state += 1

    def path_collision(self, side: str, configurations: list[np.ndarray],
                       carried: set[int] = frozenset(), clearance: float = PLANNING_CLEARANCE,
                       held: set[int] = frozenset(), other_q: list[np.ndarray] | None = None,
                       obstacles: frozenset[int] | None = None) -> Hit | None:
        """The first contact (a `Hit`) of the arm, at any of the given joint positions, with
        the fixed cell, the robot (the other arm where it is now) or a piece other than the
        `carried` ones, within `clearance`; None when every one is clear. The `held` pieces (among
        the carried) go with the hand as they sit in it now and count as the arm's, except against
        what they touch already (where they are set down, the other hand).
        With `other_q` (one per configuration), the other arm's joints are there (where it will be);
        with `obstacles`, only those bodies are obstacles."""
        arm, model, scratch = self.arms[side], self._check_model, self._scratch
        if obstacles is None:
            obstacle = self._obstacle.copy()
            obstacle[list(self._pieces - set(carried))] = True
        else:
            obstacle = self.body_mask(obstacles)
        mine_mask = self.body_mask(arm.bodies | set(held))
        scratch.qpos[:] = self.data.qpos
        scratch.mocap_pos[:], scratch.mocap_quat[:] = self.data.mocap_pos, self.data.mocap_quat
        hand = model.site_bodyid[arm.tcp_site]
        # Each free piece held is placed as it sits in the hand; what hangs on it (a thread's carrier) follows.
        free = [b for b in held if is_free(model, b)]
        in_hand = [(model.jnt_qposadr[model.body_jntadr[b]], *relative_pose(self.data, hand, b)) for b in free]
        # The robot's geoms and the held pieces' reach `clearance` further, and their bodies too:
        # MuJoCo's midphase prunes a pair of bodies of several geoms (a glass's 17) on the bodies'
        # margins, which the compiler set from their geoms' (a cup 3.6 mm from a glass's wall was
        # found clear at 5 mm when only the geoms reached further).
        reaching = list(self.robot_bodies | set(held))
        reaching_geoms = self._robot_geoms | np.isin(model.geom_bodyid, list(held))
        model.geom_margin[reaching_geoms] = clearance
        model.body_margin[reaching] = clearance
        try:
            touching = self.body_mask({other for _, other in self._near(held, clearance)}) if held else None
            self._collide_only(mine_mask[model.geom_bodyid])
            other = self.other_arm(arm)
            for k, q in enumerate(configurations):
                scratch.qpos[arm.qpos_adr] = q
                if other_q is not None:
                    scratch.qpos[other.qpos_adr] = other_q[k]
                mujoco.mj_kinematics(model, scratch)
                if in_hand:
                    for address, position, quaternion in in_hand:
                        place_relative(scratch, hand, position, quaternion, scratch.qpos[address:address + 7])
                    mujoco.mj_kinematics(model, scratch)
                mujoco.mj_collision(model, scratch)
                geoms = scratch.contact.geom[:scratch.ncon][scratch.contact.dist[:scratch.ncon] < clearance]
                if not len(geoms):
                    continue
                bodies = model.geom_bodyid[geoms]
                mine = mine_mask[bodies]
                fixed = obstacle[bodies] & ~mine
                if touching is not None:
                    # A held piece against what it is already near is no hit (where it was just
                    # picked or set down, the other hand in a hand-off).
                    from_held = np.isin(bodies, list(held))
                    fixed &= ~(touching[bodies] & from_held[:, ::-1])
                hits = np.flatnonzero((mine[:, 0] & fixed[:, 1]) | (mine[:, 1] & fixed[:, 0]))
                if len(hits):
                    g1, g2 = geoms[hits[0]]
                    b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
                    return Hit(f"{model.geom(g1).name or model.body(b1).name} - {model.geom(g2).name or model.body(b2).name}",
                               (b1, b2))
            return None
        finally:
            model.geom_margin[reaching_geoms] = self.model.geom_margin[reaching_geoms]
            model.body_margin[reaching] = self.model.body_margin[reaching]
            model.geom_contype[:], model.geom_conaffinity[:] = self._collision_bits

    def _collide_only(self, mine: np.ndarray) -> None:
        """Make the check model's collision detection find only the contacts of the geoms `mine`
        (a mask) with the others, those the model would find anyway: the other pairs (the pieces
        resting in their warehouses, most of the scene's contacts) cost narrow phases that no check
        reads. Each pair's filter (contype_a & conaffinity_b or contype_b & conaffinity_a) is kept:
        the mine geoms carry their conaffinity COLLISION_BITS up in their contype, the others their
        contype as far up in their conaffinity and no contype (compile_scene_spec holds the model's
        bits below COLLISION_BITS)."""
        contype, conaffinity = self._collision_bits
        model = self._check_model
        model.geom_contype[:] = np.where(mine, contype | (conaffinity << COLLISION_BITS), 0)
        model.geom_conaffinity[:] = np.where(mine, 0, conaffinity | (contype << COLLISION_BITS))

    def _near(self, bodies: set[int], clearance: float) -> set[tuple[int, int]]:
        """(body in `bodies`, other body) of every pair within `clearance` where they are now, found
        on the check model (where no piece sleeps: two resting pieces touch there too). The caller
        restores the collision bits."""
        model, scratch = self._check_model, self._scratch
        scratch.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(model, scratch)
        self._collide_only(np.isin(model.geom_bodyid, list(bodies)))
        mujoco.mj_collision(model, scratch)
        near = scratch.contact.dist[:scratch.ncon] < clearance
        pairs = model.geom_bodyid[scratch.contact.geom[:scratch.ncon][near]]
        mine = np.isin(pairs, list(bodies))
        return ({(int(a), int(b)) for a, b in pairs[mine[:, 0] & ~mine[:, 1]]}
                | {(int(b), int(a)) for a, b in pairs[mine[:, 1] & ~mine[:, 0]]})

    def in_human_hands(self) -> set[int]:
        """The pieces a human's hand carries now, with what goes with them: they move on."""
        carried: set[int] = set()
        for eq in self._human_grips:
            if self.data.eq_active[eq]:
                body = int(self.model.eq_obj2id[eq])
                carried |= self.assembly.group(body)
                carried |= self.riders(carried)
        return carried

    @cached_property
    def _human_grips(self) -> list[int]:
        return [self.model.equality(human_hand(index)[1]).id for index in range(1, self.agents.hands + 1)]

    def other_arm(self, arm: Arm) -> Arm:
        """The robot's arm that is not `arm`."""
        return next(other for other in self.arms.values() if other is not arm)

    def riders(self, bodies: set[int]) -> set[int]:
        """The loose pieces resting in or on `bodies` (`resting_on`), with what is attached to them:
        what goes where those bodies go."""
        return set().union(*(self.assembly.group(rider) for rider in self.resting_on(bodies))) - set(bodies)

    def resting_on(self, bodies: set[int]) -> dict[int, int]:
        """Each loose piece resting in or on one of `bodies` (touching it, its origin above its
        origin: the manual in a glass, not the foot a glass stands on) and not tethered to them, with
        the body it rests on."""
        pieces = set(self.piece_bodies())
        # A tethered piece is not a rider: it dangles.
        tethered = set().union(*(self.assembly.group(body) for body in bodies))
        resting: dict[int, int] = {}
        try:
            for body, other in sorted(self._near(bodies, RESTING_GAP)):
                if other in pieces and other not in tethered and self.data.xpos[other][2] > self.data.xpos[body][2]:
                    resting.setdefault(other, body)
        finally:
            self._check_model.geom_contype[:], self._check_model.geom_conaffinity[:] = self._collision_bits
        return resting

    def lowest_link(self, side: str, q: np.ndarray) -> float:
        """Height (m) of the arm's lowest link origin, the hand's excepted, at joint positions q."""
        arm, scratch = self.arms[side], self._scratch
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(self._check_model, scratch)
        links = [self.model.body(f"yumi_link_{k}_{SIDE[side]}").id for k in range(2, 7)]
        return float(scratch.xpos[links, 2].min())

    def thread_name(self, thread: str, product: int) -> str:
        """The carrier body of a thread named `piece.thread` of a product."""
        spec = self.layout.thread(thread)
        return thread_carrier(self.model.body(self.piece_body(spec.parent, product)).name, spec)

    def at_rest(self, body: int, speed: float = 0.01) -> bool:
        """Whether a body moves slower than `speed` (m/s, and rad/s)."""
        return bool(np.abs(self.data.cvel[body]).max() < speed)

    @property
    def control_dt(self) -> float:
        """Simulated seconds of one control tick (`step`)."""
        return self.control_substeps * self.model.opt.timestep

    def step(self) -> None:
        """One control tick: the physics steps of a control period in one call, then the checks of
        what the sensors saw in every one of them (the attachments) and the recorder."""
        self.step_physics()
        self.check_step()

    def step_physics(self) -> None:
        """The physics steps of one control period, in one call."""
        started = time.perf_counter()
        mujoco.mj_step(self.model, self.data, self.control_substeps)
        self.physics_seconds += time.perf_counter() - started
        self._state += 1

    def check_step(self) -> None:
        """After `step_physics`: the attachments switched on where the period's state warrants, and
        the recorder."""
        self.assembly.update(self.data)
        self.log_step()

    def log_step(self) -> None:
        """After `step_physics`, where the attachments have nothing to switch on: the recorder and
        the cameras only."""
        if self.recorder is not None:
            self.recorder.log(self.data)
        for camera in self.cameras:
            camera.log(self.data)

    def home_q(self, side: str) -> np.ndarray:
        return self.model.key_qpos[self._home][self.arms[side].qpos_adr].copy()

    # ---- pieces and frames -------------------------------------------------------------------

    @cached_property
    def placements(self) -> list[PiecePlacement]:
        return self.layout.piece_placements()

    def _warehouse_for(self, kind: str, agent: str | None) -> str:
        """The warehouse a sub-agent takes a kind of piece from: an arm's own (one with a target for
        it), a human's one that no arm uses (thesis §4.3: a warehouse may be doubled, one for the
        robot and one for the human), else the first that holds the kind."""
        holders = [w for w in self.layout.warehouses.values() if w.piece == kind]
        side = self.agents.side(agent) if agent is not None else None
        for warehouse in holders:
            arms = {t.arm for t in warehouse.targets}
            if (side in arms) if side else (agent is not None and not arms):
                return warehouse.name
        return holders[0].name

    def piece_body(self, kind: str, product: int, agent: str | None = None) -> int:
        """The body of product `product`'s piece of this kind (from warehouse cell `product`)."""
        warehouse = self._warehouse_for(kind, agent)
        return self.model.body(f"{warehouse}_{product}_{kind}").id

    def product_bodies(self, product: int) -> list[int]:
        """Every piece body of one product (of every warehouse, a doubled one's both)."""
        return [self.model.body(p.body).id for p in self.placements if p.cell == product]

    def piece_bodies(self) -> list[int]:
        """Every piece body of every product."""
        return [self.model.body(p.body).id for p in self.placements]

    def piece_height(self, kind: str) -> float:
        return self.layout.pieces[kind].height

    def pick_yaw(self, side: str, kind: str) -> float:
        """The yaw (rad) the layout chose for this arm's grasps in the warehouse of this piece."""
        for warehouse in self.layout.warehouses.values():
            if warehouse.piece == kind:
                for target in warehouse.targets:
                    if target.arm == side:
                        return float(np.radians(target.yaw_deg))
        return 0.0

    def _frame_site(self, name: str, product: int, agent: str | None) -> int:
        """The site of a named frame: `element.site` (product k's own `element_site_k` where the
        element has one per product, as the box's slots; of the copy of a fixture that `fixture_copy`
        gives product k, the first by default), `piece.site` or `cell.<warehouse>`."""
        owner, site = name.split(".", 1)
        if owner == CELL_FRAME:
            return self.model.site(f"warehouse_{site}_cell_{product}").id
        if owner in self.layout.pieces:
            return self.model.site(f"{self.model.body(self.piece_body(owner, product, agent)).name}_{site}").id
        if owner in self.layout.fixtures:
            owner = fixture_copy_name(owner, self.fixture_copy.get((product, owner), 1))
        per_product = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"{owner}_{site}_{product}")
        return per_product if per_product >= 0 else self.model.site(f"{owner}_{site}").id

    def frame(self, name: str, product: int, agent: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Position and rotation of a named frame (see `_frame_site`)."""
        site_id = self._frame_site(name, product, agent)
        return self.data.site_xpos[site_id].copy(), self.data.site_xmat[site_id].reshape(3, 3).copy()

    def frame_body(self, name: str, product: int, agent: str | None = None) -> int:
        """The body a named frame belongs to (what a press on that frame touches)."""
        owner, site = name.split(".", 1)
        if owner == CELL_FRAME:
            return self.model.body(f"warehouse_{site}").id
        if owner in self.layout.pieces:
            return self.piece_body(owner, product, agent)
        return int(self.model.site_bodyid[self._frame_site(name, product, agent)])

    # ---- contacts ------------------------------------------------------------------------------

    def body_mask(self, bodies: frozenset[int] | set[int]) -> np.ndarray:
        """A boolean per body of the model, true for `bodies` (the arms' masks are kept)."""
        key = frozenset(bodies)
        mask = self._masks.get(key)
        if mask is None:
            mask = np.zeros(self.model.nbody, dtype=bool)
            mask[list(key)] = True
            if len(self._masks) < 64:
                self._masks[key] = mask
        return mask

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Indices, geoms (n, 2) and bodies (n, 2) of the contacts the solver uses, once per physics
        step (the checks and the skills ask several times a step); contacts kept only within a geom's
        gap (the suction cup's reach for adhesion) touch nothing yet."""
        if self._contacts_of != self._state:
            if self.data.ncon:
                contact = self.data.contact
                indices = np.flatnonzero(contact.exclude[:self.data.ncon] == 0)
                geoms = contact.geom[indices]
                self._contact_cache = (indices, geoms, self.model.geom_bodyid[geoms].reshape(-1, 2))
            else:  # many steps: nothing touches
                self._contact_cache = self._no_contacts
            self._contacts_of = self._state
        return self._contact_cache

    def _solver_contacts(self) -> np.ndarray:
        return self._contacts()[0]

    def _contact_bodies(self) -> np.ndarray:
        return self._contacts()[2]

    def contact_force(self, bodies: frozenset[int] | set[int], others: set[int] | None = None) -> float:
        """Total normal force (N) on `bodies` from contacts with `others` (with anything when None)."""
        pairs, indices = self._contact_bodies(), self._solver_contacts()
        if not len(pairs):
            return 0.0
        mine = self.body_mask(bodies)[pairs]
        other = ~mine if others is None else self.body_mask(others)[pairs]
        hits = indices[(mine[:, 0] & other[:, 1]) | (mine[:, 1] & other[:, 0])]
        wrench = np.zeros(6)
        total = 0.0
        for index in hits:
            mujoco.mj_contactForce(self.model, self.data, int(index), wrench)
            total += wrench[0]
        return total

    def touching(self, geoms: set[int], body: int) -> bool:
        """Whether every one of `geoms` touches `body` or a piece attached to it (both fingers on a
        piece, or on the label stuck to it)."""
        contacts = self._contacts()[1]
        group = self.assembly.group(body)
        touched = set()
        for g1, g2 in contacts:
            if g1 in geoms and self.model.geom_bodyid[g2] in group:
                touched.add(int(g1))
            elif g2 in geoms and self.model.geom_bodyid[g1] in group:
                touched.add(int(g2))
        # A finger has one collision box; "every finger" is every geom given.
        return touched == set(geoms)

    def watch(self, side: str, allowed: set[int]) -> None:
        """Aim the arm's watch sensors at the bodies it may touch from now on (the arm's own excepted)."""
        allowed = sorted(set(allowed) - self.arms[side].bodies)
        if len(allowed) > WATCH_SLOTS:
            raise ValueError(f"the {side} arm may touch {len(allowed)} bodies; its watch tells {WATCH_SLOTS} apart")
        self.model.sensor_refid[self._watch_slots[side][:len(allowed)]] = allowed
        self._watch_rows[side] = 3 + len(allowed)
        self._aim_watch_map()

    def _aim_watch_map(self) -> None:
        """The rows of `_watch_map`, per arm: per sample its contacts outside itself and its aimed
        slots, then per sample and joint its position and its position's negative (against the upper
        limit and the lower limit's negative)."""
        self._watch_map[:] = 0.0
        row = column = 0
        for side in self.arms:
            counts, q = self._watch_counts[side], self._watch_q[side]
            rows, samples = self._watch_rows[side], counts.shape[1]
            for sample in range(samples):
                self._watch_map[row + sample, column + np.arange(rows) * samples + sample] = self._watch_weights[:rows]
            row, column = row + samples, column + counts.size
            for sign in (1.0, -1.0):
                self._watch_map[row + np.arange(q.size), column + np.arange(q.size)] = sign
                row += q.size
            column += q.size

    def quiet(self) -> bool:
        """Whether the last control period left nothing to look at: no watch alarm (`watch_alarm`)
        and nothing the attachments could switch on (`Assembly.may_switch`), for one gather of
        the sensors' history, one product and two comparisons."""
        indices = self.assembly.switch_indices(self.data)
        if indices is not self._quiet_of:
            self._quiet_of = indices
            self._quiet_gather = np.concatenate([self._watch_gather, *indices])
            self._quiet_split = (len(self._watch_gather), len(self._watch_gather) + len(indices[0]))
        values = self.data.history[self._quiet_gather]
        watch, found = self._quiet_split
        return not (self._watch_shown(values[:watch]) or switch_shown(values[watch:found], values[found:]))

    def watch_alarm(self) -> bool:
        """Whether, in any physics step of the last control period, either arm touched a body outside
        itself and what `watch` gave it, or had a joint past its limit; False on nearly every tick,
        for one gather and one product (`touched_outside` and `joint_limit_violation` tell which)."""
        return self._watch_shown(self.data.history[self._watch_gather])

    def _watch_shown(self, values: np.ndarray) -> bool:
        """`watch_alarm` on the history's values at `_watch_gather`."""
        return bool((self._watch_map @ values > self._watch_threshold).any())

    def touched_outside(self, side: str) -> bool:
        """Whether, in any physics step of the last control period, the arm touched a body other than
        itself and those `watch` gave it: in that step its contacts with anything outnumbered those
        within itself and with the given bodies."""
        rows = self._watch_rows[side]
        return bool((self._watch_weights[:rows] @ self.data.history[self._watch_counts[side][:rows]] > 0).any())

    def touched_other_arm(self, side: str) -> bool:
        """Whether the arm touched the other in any physics step of the last control period."""
        return bool(self.data.history[self._watch_counts[side][2]].any())

    def joint_limit_violation(self, side: str) -> float:
        """How far (rad) the arm's joints went past their limits in any physics step of the last
        control period; 0 when within."""
        q = self.data.history[self._watch_q[side]]  # (samples, 7)
        low, high = self._watch_q_range[side]
        return max(0.0, float((low - q).max()), float((q - high).max()))

    def contacts_with(self, bodies: frozenset[int]) -> set[tuple[int, int]]:
        """(body in `bodies`, other body) of every contact of `bodies` with a body outside them."""
        pairs = self._contact_bodies()
        if not len(pairs):
            return set()
        mine = self.body_mask(bodies)[pairs]
        first, second = mine[:, 0] & ~mine[:, 1], mine[:, 1] & ~mine[:, 0]
        return ({(int(a), int(b)) for a, b in pairs[first]}
                | {(int(b), int(a)) for a, b in pairs[second]})
