"""The runtime of the assembly: switches press fits, threads and leashes on when the physics says so.

The scene (cell/scene.py) holds, per product, inactive weld equalities (`snap_*` press fits,
`screw_*` thread engagements) and slack leash tendons. `Assembly.update(data)`, called by the
executor every physics step (or every few), looks at the contact forces and the poses and:

- a press fit snaps (its weld switches on, holding the pose of that instant) when the normal contact
  force between child and parent exceeds the fit's snap force and the child is coaxial with the
  parent and not tilted;
- a thread engages (the piece is welded to the parent's thread carrier, whose hinge and slide are
  coupled by the pitch) when the piece sits coaxially at the thread's start and is turned in the
  screwing sense; turning it further drives the slide to the end of its travel;
- a leash tethers the small cap (its tendon's range shrinks to its length) when the large cap's
  leash is pressed on it.

Attachments are never undone: an assembled shaker stays assembled.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

# Snap force of a polypropylene press fit (an assumption: no datasheet for the shaker; a few tens
# of newtons is typical of small PP snap fits, and the arm's 20 N-class press of physics.md reaches it).
SNAP_FORCE_N = 15.0
# A label's pressure-sensitive adhesive holds once pressed; assumed 5 N over its 6 cm².
LABEL_FORCE_N = 5.0
# Alignment for a fit or a thread: the child's axis within 3 mm of the parent's, tilted under 5°.
COAXIAL_TOLERANCE_M = 3e-3
TILT_TOLERANCE_RAD = np.radians(5.0)
# A thread catches when the piece's mating face is this close to the thread's start (along the
# axis) and it turns faster than this in the screwing sense.
THREAD_START_TOLERANCE_M = 1.5e-3
THREAD_CATCH_SPEED_RAD_S = 0.5
# A leash is pressed on when the contact force between it and the small cap exceeds this.
LEASH_FORCE_N = SNAP_FORCE_N
# Where the screwed piece's mating face is, in its frame, and whether its z runs along the
# carrier's z (into the thread) or against it: the small cap's bottom face meets the spout with
# its z against the carrier's; the large cap's rim (top of its 6 mm ring wall on its 3 mm floor,
# layout.toml) meets the glass's mouth with the cap turned over, z along the carrier's.
THREAD_MATING = {
    "small_caps": (np.zeros(3), -1.0),
    "large_caps": (np.array([0.0, 0.0, 0.009]), 1.0),
}


@dataclass(frozen=True)
class Event:
    """One attachment switched on at simulated `time`: kind is snap, screw or leash."""

    time: float
    kind: str
    name: str


def _pose(data: mujoco.MjData, body: int) -> tuple[np.ndarray, np.ndarray]:
    return data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()


def _aligned(data: mujoco.MjData, child: int, parent: int, child_point: np.ndarray, axis_sign: float,
             axial_tolerance: float | None) -> bool:
    """Is `child_point` (child frame) on the parent's z axis and the child's z along sign * parent z?
    With axial_tolerance, also within that distance of the parent's origin along the axis."""
    parent_pos, parent_rot = _pose(data, parent)
    child_pos, child_rot = _pose(data, child)
    local = parent_rot.T @ (child_pos + child_rot @ child_point - parent_pos)
    tilt = np.arccos(np.clip(axis_sign * child_rot[:, 2] @ parent_rot[:, 2], -1.0, 1.0))
    if np.hypot(local[0], local[1]) > COAXIAL_TOLERANCE_M or tilt > TILT_TOLERANCE_RAD:
        return False
    return axial_tolerance is None or abs(local[2]) <= axial_tolerance


def relative_pose(data: mujoco.MjData, body1: int, body2: int) -> np.ndarray:
    """Pose of body2 in body1's frame (position, quaternion): a weld's relpose that holds them as they are."""
    pos1, rot1 = _pose(data, body1)
    inverse, relative = np.zeros(4), np.zeros(4)
    mujoco.mju_negQuat(inverse, data.xquat[body1])
    mujoco.mju_mulQuat(relative, inverse, data.xquat[body2])
    return np.concatenate([rot1.T @ (data.xpos[body2] - pos1), relative])


class Assembly:
    """Watches one model's attachments. It writes the welds' relpose and the leashes' range into
    `model` when they switch on, so use one Assembly (and one simulation) per model."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.events: list[Event] = []
        self._snaps, self._screws, self._leashes = [], [], []
        for eq in range(model.neq):
            name = model.equality(eq).name
            if model.eq_type[eq] != mujoco.mjtEq.mjEQ_WELD or not name.startswith(("snap_", "screw_")):
                continue
            child, parent = int(model.eq_obj1id[eq]), int(model.eq_obj2id[eq])
            if name.startswith("snap_"):
                force = LABEL_FORCE_N if model.body(child).name.endswith("_label") else SNAP_FORCE_N
                self._snaps.append((eq, child, parent, force))
            else:
                point, sign = THREAD_MATING[_child_warehouse(name)]
                self._screws.append((eq, child, parent, point, sign))
        for tendon in range(model.ntendon):
            name = model.tendon(tendon).name
            if name.startswith("leash_"):
                cell = name.removeprefix("leash_")
                small = model.site_bodyid[model.wrap_objid[model.tendon_adr[tendon]]]
                large = model.site_bodyid[model.wrap_objid[model.tendon_adr[tendon] + 1]]
                self._leashes.append((tendon, int(small), int(large), cell))

    # -- queries ------------------------------------------------------------------------------
    def is_attached(self, child: str, parent: str) -> bool:
        """Is body `child` snapped onto, or screwed on the thread of, body `parent`?"""
        child_id, parent_id = self.model.body(child).id, self.model.body(parent).id
        # A thread's weld holds the piece to the carrier, a child body of `parent`.
        return any(c == child_id and parent_id in (p, self.model.body_parentid[p])
                   for c, p in self._attached_pairs())

    def thread_progress(self, carrier: str, data: mujoco.MjData) -> float:
        """How far a thread is screwed (0 at its start, 1 home), by its carrier body's name."""
        joint = self.model.joint(f"{carrier}_advance")
        low, high = self.model.jnt_range[joint.id]
        return float((data.qpos[self.model.jnt_qposadr[joint.id]] - low) / (high - low))

    def is_tethered(self, cell: int) -> bool:
        """Is product `cell`'s small cap held by its large cap's leash?"""
        return any(e.kind == "leash" and e.name == f"leash_{cell}" for e in self.events)

    def _attached_pairs(self) -> list[tuple[int, int]]:
        switched_on = {e.name for e in self.events}
        return [(c, p) for eq, c, p, *_ in self._snaps + self._screws
                if self.model.equality(eq).name in switched_on]

    # -- the update ---------------------------------------------------------------------------
    def update(self, data: mujoco.MjData) -> list[Event]:
        """Switch on whatever the current state warrants; returns the new events."""
        forces = self._contact_forces(data)
        new = []
        for eq, child, parent, threshold in self._snaps:
            if (not data.eq_active[eq] and forces.get((min(child, parent), max(child, parent)), 0.0) > threshold
                    and _aligned(data, child, parent, np.zeros(3), 1.0, None)):
                new.append(self._weld(data, eq, child, parent, "snap"))
        for eq, child, carrier, point, sign in self._screws:
            if (not data.eq_active[eq] and self._turning_in(data, child, carrier)
                    and _aligned(data, child, carrier, point, sign, THREAD_START_TOLERANCE_M)):
                new.append(self._weld(data, eq, child, carrier, "screw"))
        for tendon, small, large, cell in self._leashes:
            if (not self.is_tethered(int(cell))
                    and forces.get((min(small, large), max(small, large)), 0.0) > LEASH_FORCE_N):
                length = max(float(data.ten_length[tendon]), 1e-3)
                self.model.tendon_range[tendon, 1] = length
                new.append(Event(float(data.time), "leash", self.model.tendon(tendon).name))
        self.events.extend(new)
        return new

    def _contact_forces(self, data: mujoco.MjData) -> dict[tuple[int, int], float]:
        """Total normal contact force per pair of bodies (lower id first)."""
        forces: dict[tuple[int, int], float] = {}
        wrench = np.zeros(6)
        for index in range(data.ncon):
            contact = data.contact[index]
            pair = sorted((int(self.model.geom_bodyid[contact.geom1]), int(self.model.geom_bodyid[contact.geom2])))
            mujoco.mj_contactForce(self.model, data, index, wrench)
            forces[(pair[0], pair[1])] = forces.get((pair[0], pair[1]), 0.0) + wrench[0]
        return forces

    def _turning_in(self, data: mujoco.MjData, child: int, carrier: int) -> bool:
        """Is the child turning about the carrier's z in the screwing sense (right-hand thread)?"""
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_BODY, child, velocity, 0)
        carrier_velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_BODY, carrier, carrier_velocity, 0)
        axis = data.xmat[carrier].reshape(3, 3)[:, 2]
        return float((velocity[:3] - carrier_velocity[:3]) @ axis) > THREAD_CATCH_SPEED_RAD_S

    def _weld(self, data: mujoco.MjData, eq: int, child: int, parent: int, kind: str) -> Event:
        """Switch weld `eq` on, holding child and parent in the pose they have now."""
        mujoco.mj_kinematics(self.model, data)  # after mj_step, xpos lags qpos by one step
        self.model.eq_data[eq, 3:10] = relative_pose(data, child, parent)
        data.eq_active[eq] = 1
        return Event(float(data.time), kind, self.model.equality(eq).name)


def _child_warehouse(screw_name: str) -> str:
    """`screw_<cell>_<child warehouse>_<parent warehouse>` → the child warehouse."""
    body = screw_name.split("_", 2)[2]
    return next(w for w in THREAD_MATING if body.startswith(f"{w}_"))
