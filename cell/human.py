"""Human sub-actions, applied kinematically: there is no human model, so a mocap "hand" carries each
piece along a path over the human's duration and leaves it where the sub-action puts it, attached
as a robot would attach it. Any order the workflow allows can then be executed in the cell."""

import mujoco
import numpy as np

from cell.ahead import Ahead, Skill, ticks_while
from cell.assembly import Assembly, weld_now
from cell.motion import control_period, tick_times
from cell.poses import slerp, upright_on, yaw_of
from cell.scene import human_hand
from cell.simulation import is_free, place_relative, relative_pose
from cell.subactions import PieceResult, SubAction

# The hand lifts a piece this high over everything on the way, and sets it down this far above its place.
CARRY_HEIGHT = 0.12
SET_DOWN_HEIGHT = 0.002
# A piece moved with what it rests on is given this downward speed (m/s): MuJoCo skips a sleeping
# tree's kinematics and wakes it for a nonzero velocity (or a force).
WAKE_SPEED = 1e-6
# Fraction of each carry spent lifting, travelling and lowering (the rest: letting the piece arrive).
PHASES = (0.25, 0.45, 0.2)
# The carried piece comes within this of its goal before the hand lets go (waiting at most so long).
ARRIVAL_TOLERANCE = 0.001
MAX_ARRIVAL_WAIT = 0.3
# Fraction of a screwing sub-action spent turning the thread home.
SCREW_SHARE = 0.4


def _smooth(s: float) -> float:
    """A rest-to-rest blend (quintic smoothstep) of 0..1."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


class _Along:
    """Loose pieces moved with what they rest on, kinematically: each rider (and what is attached to
    it) kept where it lay relative to its support (its free joint set, at rest), once a control tick."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, resting: dict[int, int], assembly: Assembly) -> None:
        self.data = data
        self.riders = set().union(*(assembly.group(rider) for rider in resting))
        self._joints = [(support, model.jnt_qposadr[model.body_jntadr[b]], model.jnt_dofadr[model.body_jntadr[b]],
                         *relative_pose(data, support, b))
                        for rider, support in resting.items() for b in sorted(assembly.group(rider)) if is_free(model, b)]

    def __call__(self) -> None:
        for support, qpos, dof, position, quaternion in self._joints:
            place_relative(self.data, support, position, quaternion, self.data.qpos[qpos:qpos + 7])
            self.data.qvel[dof:dof + 6] = 0.0
            self.data.qvel[dof + 2] = -WAKE_SPEED


class HumanHand:
    """The mocap hand of one human sub-agent (`agent`) in one cell simulation."""

    def __init__(self, cell: "object", agent: str) -> None:
        self.cell, self.model, self.data, self.agent = cell, cell.model, cell.data, agent
        body, grip = human_hand(cell.agents.hand_index(agent))
        self.mocap = int(self.model.body_mocapid[self.model.body(body).id])
        self.weld = self.model.equality(grip).id

    def _carry(self, body: int, goal: np.ndarray, goal_rotation: np.ndarray, seconds: float,
               set_down: bool = True) -> Skill:
        """Grip `body` where it is, carry its origin to `goal` turning it to `goal_rotation` over
        `seconds`, let go. The hand passes through things (there is no human model): the carried
        pieces do not collide until they are set down. The loose pieces resting in or on them (the
        manual in a glass) go along as they lie."""
        model, data = self.model, self.data
        start = data.xpos[body].copy()
        start_quat, goal_quat = data.xquat[body].copy(), np.zeros(4)
        mujoco.mju_mat2Quat(goal_quat, goal_rotation.flatten())
        data.mocap_pos[self.mocap], data.mocap_quat[self.mocap] = start, start_quat
        mujoco.mj_kinematics(model, data)
        weld_now(model, data, self.weld, body)
        # What the hand carries: the piece and what is rigidly attached to it (a tethered piece dangles).
        group = self.cell.assembly.group(body, tethered=False)
        along = _Along(model, data, self.cell.resting_on(group), self.cell.assembly)
        carried = [g for g in range(model.ngeom) if model.geom_bodyid[g] in group | along.riders]
        collision_bits = model.geom_contype[carried].copy(), model.geom_conaffinity[carried].copy()
        model.geom_contype[carried] = model.geom_conaffinity[carried] = 0
        high = max(start[2], goal[2]) + CARRY_HEIGHT
        waypoints = [start, np.array([*start[:2], high]), np.array([*goal[:2], high]), goal]
        t0 = data.time
        try:
            # The hand's path, tick by tick, planned ahead.
            poses, times = [], tick_times(model, data)
            now = next(times)
            for phase, fraction in enumerate(PHASES):
                duration = max(fraction * seconds, control_period(model))
                phase_start = now
                while (t := now - phase_start) < duration:
                    blend = _smooth(t / duration)
                    # The piece turns while it travels (phase 1), e.g. an upper part overturned onto its base.
                    turned = blend if phase == 1 else float(phase > 1)
                    poses.append(np.concatenate([waypoints[phase] + (waypoints[phase + 1] - waypoints[phase]) * blend,
                                                 slerp(start_quat, goal_quat, turned)]))
                    now = next(times)
            yield Ahead(len(poses), mocap=self.mocap, mocap_pose=np.array(poses),
                        along=along if along.riders else None)
            # The weld is a soft constraint: the piece trails a moving hand; let it arrive before letting go.
            while (np.linalg.norm(data.xpos[body] - goal) > ARRIVAL_TOLERANCE
                   and data.time - t0 < seconds + MAX_ARRIVAL_WAIT):
                along()
                yield
        finally:
            # On every path, a job dropped mid-carry (a timeout, an instability) included: the carried
            # pieces collide again.
            model.geom_contype[carried], model.geom_conaffinity[carried] = collision_bits
        if set_down:
            self._let_go(group)
        yield from self._idle(t0, seconds)

    def _let_go(self, group: set[int]) -> None:
        """Open the hand on the pieces `group`, and keep them awake long enough to fall the set-down
        height: at rest in the still hand, a piece would otherwise fall asleep the step it is let
        go (switching the weld off wakes nothing) and stay 2 mm over its place, touching nothing (a
        manual over the floor of its glass, left behind when the glass was carried away)."""
        model, data = self.model, self.data
        data.eq_active[self.weld] = 0
        for body in group:
            if is_free(model, body):
                tree = model.body_treeid[body]
                if data.tree_asleep[tree] < 0:  # awake, counting down to sleep: the count starts again
                    data.tree_asleep[tree] = -mujoco.mjMINAWAKE
                else:
                    data.qvel[model.jnt_dofadr[model.body_jntadr[body]] + 2] = -WAKE_SPEED

    def _idle(self, start: float, seconds: float) -> Skill:
        """Nothing to do until `seconds` have passed since `start` (planned ahead)."""
        ticks = len(ticks_while(self.model, self.data, lambda t: t - start < seconds))
        if ticks:
            yield Ahead(ticks)

    def _turn_home(self, carrier: str, seconds: float) -> Skill:
        """Turn an engaged thread to its end, kinematically like every human motion: its carrier's
        coupled turn and advance are driven to their ends, and the piece, welded to the carrier,
        goes with them."""
        thread = self.cell.assembly.threads[carrier]
        data, dt = self.data, control_period(self.model)
        turn_dof = self.model.jnt_dofadr[self.model.joint(f"{carrier}_turn").id]
        advance_dof = self.model.jnt_dofadr[self.model.joint(f"{carrier}_advance").id]
        start_turn, start_advance = data.qpos[thread.turn_qpos], data.qpos[thread.advance_qpos]
        t0 = data.time
        while (t := data.time - t0) < seconds:
            fraction = _smooth(t / seconds)
            turn = start_turn + (thread.turns - start_turn) * fraction
            advance = start_advance + (thread.travel - start_advance) * fraction
            data.qvel[turn_dof] = (turn - data.qpos[thread.turn_qpos]) / dt
            data.qvel[advance_dof] = (advance - data.qpos[thread.advance_qpos]) / dt
            data.qpos[thread.turn_qpos], data.qpos[thread.advance_qpos] = turn, advance
            yield
        data.qvel[turn_dof] = data.qvel[advance_dof] = 0.0

    def _yaw(self, result: PieceResult, product: int, body: int, frame: np.ndarray) -> float | None:
        """The heading (degrees from world x) a result sets its piece at: its `yaw`, or the one that
        turns its `facing` piece's x along the frame's x (the piece turns with it), or None: as it is."""
        if result.facing is None:
            return result.yaw_deg
        facing = self.data.xmat[self.cell.piece_body(result.facing, product, self.agent)].reshape(3, 3)
        return float(np.degrees(yaw_of(frame) + yaw_of(self.data.xmat[body].reshape(3, 3)) - yaw_of(facing)))

    def perform(self, sub_action: SubAction, product: int, duration: float) -> Skill:
        """Carry every piece the sub-action moves to its place, then make its attachments."""
        moves = [r for r in sub_action.results if r.at is not None or r.screwed_on is not None]
        share = duration / max(len(moves), 1)
        start = self.data.time
        assembly = self.cell.assembly
        for result in sub_action.results:
            body = self.cell.piece_body(result.piece, product, self.agent)
            if result.at is not None:
                position, rotation = self.cell.frame(result.at, product, self.agent)
                goal = position + rotation[:, 2] * (result.height + SET_DOWN_HEIGHT)
                yield from self._carry(body, goal, upright_on(rotation, self.data.xmat[body].reshape(3, 3),
                                                              self._yaw(result, product, body, rotation),
                                                              result.flipped), share)
            if result.attached_to is not None:
                assembly.attach(self.data, body, self.cell.piece_body(result.attached_to, product, self.agent))
            if result.screwed_on is not None:
                carrier = self.cell.thread_name(result.screwed_on, product)
                position, rotation = assembly.thread_start_pose(carrier, self.data)
                yield from self._carry(body, position, rotation, share * (1 - SCREW_SHARE), set_down=False)
                assembly.engage(self.data, carrier, body)
                self._let_go(self.cell.assembly.group(body, tethered=False))
                yield from self._turn_home(carrier, share * SCREW_SHARE)
        yield from self._idle(start, duration)
