"""One YuMi arm in the simulated cell: its joints, actuators, tool sites, and the reference it tracks.

The arm's position actuators follow a reference `q_ref` with velocity feed-forward
(`ctrl = q_ref + (kv/kp)·qd_ref`, physics.md: it removes most of the 20 ms lag); every skill moves
the arm only by changing that reference, and the executor steps the physics.
"""

from dataclasses import dataclass, field

import mujoco
import numpy as np

from cell.motion import arm_actuators, servo_lead
from cell.reach import SIDE, arm_joint_names, subtree_bodies, vacuum_stroke_joint

# The time step (s) of the motion an arm says it follows (`Arm.reserve`): its collision checks'.
RESERVED_PERIOD = 0.02

@dataclass
class Arm:
    """Handles of one arm in a compiled cell model, and the reference it is commanded to."""

    side: str
    model: mujoco.MjModel
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    joint_ids: np.ndarray
    joint_range: np.ndarray  # (7, 2): the joints' lower and upper limits (rad)
    actuators: np.ndarray
    feed_forward: np.ndarray
    finger_actuator: int
    finger_qpos_adr: int
    finger_geoms: np.ndarray
    vacuum_actuator: int
    vacuum_pad_geom: int
    stroke_actuator: int
    stroke_qpos_adr: int
    tcp_site: int
    vacuum_site: int
    bodies: frozenset[int]
    q_ref: np.ndarray
    # The motion the arm follows now, for the other arm's planner: its joint positions every
    # `RESERVED_PERIOD` s from the simulated time `reserved_since` (none: where it is is all there is).
    reserved_since: float = 0.0
    reserved: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    # Since when (simulated s) the arm waits for the other one to move on; None while it does not.
    waiting_since: float | None = None
    # Whether it may give way to the other arm now: in a step that it can start again (not on its way home).
    may_give_way: bool = False

    @classmethod
    def of(cls, model: mujoco.MjModel, side: str) -> "Arm":
        s = SIDE[side]
        joints = np.array([model.joint(name).id for name in arm_joint_names(side)])
        actuators = arm_actuators(model, side)
        finger_joint = model.joint(f"gripper_{s}_joint").id
        fingers = [model.body(f"gripper_{s}_finger_{f}").id for f in ("r", "l")]
        finger_geoms = np.array([g for g in range(model.ngeom)
                                 if model.geom_bodyid[g] in fingers and model.geom_contype[g]])
        return cls(
            side=side, model=model,
            qpos_adr=model.jnt_qposadr[joints].copy(), dof_adr=model.jnt_dofadr[joints].copy(),
            joint_ids=joints, joint_range=model.jnt_range[joints].copy(), actuators=actuators,
            feed_forward=servo_lead(model, actuators),
            finger_actuator=model.actuator(f"gripper_{s}").id,
            finger_qpos_adr=int(model.jnt_qposadr[finger_joint]), finger_geoms=finger_geoms,
            vacuum_actuator=model.actuator(f"vacuum_{s}").id, vacuum_pad_geom=model.geom(f"gripper_{s}_vacuum_pad").id,
            stroke_actuator=model.actuator(f"vacuum_{s}_stroke").id,
            stroke_qpos_adr=int(model.jnt_qposadr[model.joint(vacuum_stroke_joint(side)).id]),
            tcp_site=model.site(f"tcp_{s}").id, vacuum_site=model.site(f"vacuum_{s}").id,
            bodies=frozenset(subtree_bodies(model, f"yumi_link_1_{s}")),
            q_ref=np.zeros(len(joints)),
        )

    def q(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qpos_adr].copy()

    def command(self, data: mujoco.MjData, q_ref: np.ndarray, qd_ref: np.ndarray | None = None) -> None:
        """Track `q_ref` (with velocity `qd_ref` as feed-forward)."""
        self.q_ref = np.array(q_ref, dtype=float)
        data.ctrl[self.actuators] = self.q_ref + (0.0 if qd_ref is None else self.feed_forward * qd_ref)

    def reserve(self, since: float, positions: np.ndarray) -> None:
        """Say that the arm follows `positions` (every RESERVED_PERIOD s) from simulated time `since`."""
        self.reserved_since, self.reserved = since, positions

    def at_rest(self) -> None:
        """Follows no motion and waits for nothing (a reset cell, a restored state: no skill runs)."""
        self.reserved_since, self.reserved = 0.0, self.reserved[:0]
        self.waiting_since, self.may_give_way = None, False

    def moving(self, time: float) -> bool:
        """Whether the motion the arm follows goes on at simulated `time`."""
        return round((time - self.reserved_since) / RESERVED_PERIOD) < len(self.reserved)

    def reserved_at(self, time: float) -> np.ndarray:
        """Where the motion the arm follows puts it at simulated `time` (where it ends, past its end)."""
        index = round((time - self.reserved_since) / RESERVED_PERIOD)
        return self.reserved[min(max(index, 0), len(self.reserved) - 1)]

    def hold(self, data: mujoco.MjData) -> None:
        """Hold the last reference, at rest."""
        data.ctrl[self.actuators] = self.q_ref

    def site_pose(self, data: mujoco.MjData, site: int) -> tuple[np.ndarray, np.ndarray]:
        return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()

    def site_jacobian(self, data: mujoco.MjData, site: int) -> np.ndarray:
        """6×7 Jacobian (linear over angular) of a tool site on the arm's joints."""
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, data, jacp, jacr, site)
        return np.vstack([jacp[:, self.dof_adr], jacr[:, self.dof_adr]])

