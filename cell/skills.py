"""Skill primitives of the YuMi arms, and the interpreter that runs a sub-action's steps.

Every primitive is a generator: it writes the arm's commands for the coming physics step and
yields, and the executor steps the physics once for all the arms (and the human) that are working.
So the two arms run concurrently in one simulation. A primitive that cannot do its job raises
`SkillFailure` with one of `CAUSES`; its success is read from the simulated state, never assumed.

Moves: joint-space point-to-point moves and straight tool lines, timed by ruckig (`cell/motion.py`).
Contact work (pressing, screwing) is a differential-kinematics loop on the tool's twist, with the
press force from MuJoCo's contact forces (an admittance law, physics.md).
"""

from collections.abc import Generator, Iterable, Iterator
from functools import cache
from dataclasses import dataclass

import numpy as np

from cell.arm import Arm
from cell.motion import MIN_LINE_LENGTH_M, JointLimits, MotionError, plan_joint_move, plan_tcp_line
from cell.poses import tool_down, tool_facing, upright_on, yaw_of
from cell.reach import VACUUM_EXTENDED, VACUUM_RETRACTED
from cell.simulation import PLANNING_CLEARANCE
from cell.subactions import Step

Skill = Generator[None, None, None]

CAUSES = ("ik", "missing piece", "grasp missed", "dropped", "collision", "force never reached",
          "not attached", "thread not engaged", "timeout", "joint limit", "instability", "misplaced",
          "setup")

# Heights of the approach and retreat lines above a grasp, a seat or a press point (m), and of
# the lift with a piece in the hand: over the neighbouring pieces, whatever swings below the hand.
CLEARANCE = 0.06
LIFT = 0.12
# A move that would hit something goes by way of the pose this much above its goal.
VIA_HEIGHT = 0.15
# Fingers: stroke speed of the Smart Gripper (25 mm/s, facts SG) and the squeeze once in contact.
FINGER_SPEED = 0.025
FINGER_OPEN = 0.025
FINGER_HOME = 0.0125
# Fingers letting go open this much (per finger) beyond the piece.
RELEASE_CLEARANCE = 0.003
# Fingertips this far above the bottom of a piece stay clear of the 6 mm pocket walls (physics.md).
DEFAULT_GRASP_HEIGHT = 0.008
# A grasp or a vacuum hold counts when the piece has followed a lift within this fraction.
LIFT_FOLLOW_FRACTION = 0.8
# A piece further than this from where a pick expects it (`from`) is missing.
MISSING_DISTANCE = 0.02
VACUUM_SETTLE = 0.1
# A piece slid by the cup: within this of the distance asked, after at most this many lines.
PULL_TOLERANCE = 0.003
PULL_TRIES = 4
STROKE_TOLERANCE = 0.0005
STROKE_TIMEOUT = 1.0
# A frame whose z is within 25° of world up is a top face (picked with the tool pointing down).
FACING_UP = np.cos(np.radians(25.0))
# How far an arm backs off along its tool after letting go where it is (m).
RELEASE_BACKOFF = 0.02
# Room an arm holding a piece out for the other keeps to the cell (m).
HOLD_OUT_CLEARANCE = 0.025
# The press: a guarded move at its speed bound until the force passes half its target, then an
# admittance law (physics.md: 2e-4 (m/s)/N held 20 N within 10 %; 1e-3 settles faster here without
# overshoot); how long the force must hold within 10 % before the press counts.
PRESS_ADMITTANCE = 1e-3
PRESS_MAX_SPEED = 0.03
PRESS_HOLD = 0.25
PRESS_TIMEOUT = 5.0
# The contact force is low-passed (first order, 20 ms) as a wrist force sensor's signal is: a finger
# rocking on a piece set down a millimetre off makes the raw per-step force chatter by ±15 %.
PRESS_FORCE_FILTER_S = 0.02
# Screwing by wrist strokes (§4.1: the YuMi screws by turning its wrist and regrasping).
SCREW_STROKE = np.radians(150.0)
SCREW_SPEED = 3.0  # rad/s of the wrist during a stroke
SCREW_MAX_STROKES = 10
# A thread is turned tight: to this fraction of its travel, or home and advancing less than
# SCREW_STALL_PROGRESS of its travel in SCREW_STALL_WINDOW (seated on its face).
SCREW_TIGHT = 0.98
SCREW_STALL_PROGRESS = 0.002
SCREW_STALL_WINDOW = 0.1
# Room a screwing arm's joints (the flange's excepted) keep to their limits where the elbow allows.
JOINT_ROOM = np.radians(20.0)
# Pull (1/s) of a screwing wrist back onto the thread's axis where the screwing started.
SCREW_HOLD_GAIN = 10.0
DAMPING = 1e-4
# Joints moved by a twist keep this far inside their ranges (rad).
LIMIT_MARGIN = np.radians(1.0)
# Pull (1/s) of the null-space posture term of a twist.
POSTURE_GAIN = 2.0


class SkillFailure(Exception):
    """A primitive that did not achieve its result; `cause` is one of CAUSES."""

    def __init__(self, cause: str, detail: str) -> None:
        assert cause in CAUSES, cause
        super().__init__(f"{cause}: {detail}")
        self.cause, self.detail = cause, detail


def _about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` about the unit vector `axis` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _samples(trajectory: "object", period: float = 0.02) -> list[np.ndarray]:
    """Joint positions along a trajectory every `period` s (and its end), for a collision check."""
    times = np.append(np.arange(0.0, trajectory.duration, period), trajectory.duration)
    return [trajectory.sample(t)[0] for t in times]


@dataclass
class Held:
    """A piece in the hand, and how it is held."""

    body: int
    mode: str  # "fingers" or "vacuum"


class ArmSkills:
    """The primitives of one arm working on one product of the cell."""

    def __init__(self, cell: "object", arm: Arm, product: int, agent: str,
                 handled: tuple[int, ...] = ()) -> None:
        self.cell, self.arm, self.product, self.agent = cell, arm, product, agent
        # The pieces the sub-action moves: not obstacles to its planned moves (a tethered piece dangles).
        self.handled = handled
        # Acceleration and jerk as a fraction of the arm's limits (RAPID's AccSet), for the moves
        # that follow in this sub-action.
        self.acceleration_fraction = 1.0
        self.model, self.data = cell.model, cell.data
        self.held = None
        # The piece a move goes to pick: an obstacle on the way there, though the sub-action moves it.
        self._avoiding: frozenset[int] = frozenset()

    @property
    def held(self) -> Held | None:
        return self._held

    @held.setter
    def held(self, held: Held | None) -> None:
        # The cell knows what each hand holds: the other arm waits on it in a hand-off.
        self._held = held
        self.cell.holding[self.arm.side] = None if held is None else held.body

    # ---- motion ------------------------------------------------------------------------------

    @property
    def limits(self) -> JointLimits:
        limits = self.cell.limits[self.arm.side]
        f = self.acceleration_fraction
        return JointLimits(limits.velocity, limits.acceleration * f, limits.jerk * f)

    def acc_set(self, fraction: float) -> Skill:
        """Lower the arm's accelerations and jerks to `fraction` of its limits for the rest of the
        sub-action (as RAPID's AccSet does): a tall, top-held shaker must not swing."""
        if not 0.0 < fraction <= 1.0:
            raise SkillFailure("ik", f"acc_set fraction {fraction} is not in (0, 1]")
        self.acceleration_fraction = fraction
        yield

    def _follow(self, trajectory: "object") -> Skill:
        start = self.data.time
        while (t := self.data.time - start) < trajectory.duration:
            q, qd = trajectory.sample(t)
            self.arm.command(self.data, q, qd)
            yield
        q, _ = trajectory.sample(trajectory.duration)
        self.arm.command(self.data, q)
        yield

    def move_to(self, position: np.ndarray, rotation: np.ndarray, site: int | None = None,
                away: np.ndarray | None = None, avoiding: int | None = None) -> Skill:
        """Point-to-point joint move to a tool pose (IK for the goal, ruckig for the timing).

        Where the direct move would hit the cell or the other arm, the move goes by way of a pose
        VIA_HEIGHT away from the goal (above it, or along `away`: coming onto the goal from there),
        of `home` (the arm's known clear pose), or both. With `avoiding`, that piece (and what is
        attached to it) is an obstacle on the way: the one the move goes to pick.
        """
        self._avoiding = frozenset(self.cell.assembly.group(avoiding)) if avoiding is not None else frozenset()
        try:
            yield from self._move_to(position, rotation, site, away)
        finally:
            self._avoiding = frozenset()

    def _move_to(self, position: np.ndarray, rotation: np.ndarray, site: int | None,
                 away: np.ndarray | None) -> Skill:
        name = self._site_name(site)
        here_p, here_r = self.arm.site_pose(self.data, site if site is not None else self.arm.tcp_site)

        @cache
        def up() -> list[np.ndarray]:
            # Up from where the arm is first: away from what it has just worked on.
            q = self._solve_or_none(here_p + [0.0, 0.0, VIA_HEIGHT], here_r, name)
            return [] if q is None else [q]

        @cache
        def vias() -> list[np.ndarray]:
            # Half way, high over both ends: a joint move between far apart poses may sag between
            # them; then over the goal (and `away` from it).
            middle_p = (here_p + position) / 2
            middle_p[2] = max(here_p[2], position[2]) + VIA_HEIGHT
            points = [middle_p] + [position + VIA_HEIGHT * d for d in [np.array([0.0, 0.0, 1.0])]
                                   + ([away] if away is not None else [])]
            return [q for q in (self._solve_or_none(p, rotation, name) for p in points) if q is not None]

        def routes() -> Iterator[list[np.ndarray]]:
            # Generated as they are tried: a via is solved only once the routes before it hit.
            home = self.cell.home_q(self.arm.side)
            for goal in self._goal_solutions(position, rotation, name):
                for first in ([], "up"):
                    if first == "up" and not up():
                        continue
                    start = up() if first == "up" else []
                    yield start + [goal]
                    yield from (start + [via, goal] for via in vias())
                    yield start + [home, goal]
                    yield from (start + [home, via, goal] for via in vias())

        try:
            yield from self._move_by_first_clear(routes())
        except SkillFailure as failure:
            if failure.cause != "collision":
                raise
            # Every joint move would hit: a straight line over to the goal, at the higher of the two
            # heights (MoveL), then straight down onto it.
            high = np.array([position[0], position[1], max(here_p[2], position[2])])
            try:
                over = plan_tcp_line(self.cell.ik, self._reference_qpos(), self.arm.side, high, rotation, site=name,
                                     limits=self.limits)
            except MotionError:
                raise failure from None
            if self._hit(_samples(over)) is not None:
                raise failure from None
            yield from self._follow(over)
            if high[2] - position[2] > 1e-3:
                yield from self.line_to(position, site=site)

    def _hit(self, configurations: list[np.ndarray], clearance: float = PLANNING_CLEARANCE,
             empty_handed: bool = False) -> str | None:
        """The first contact of the arm, and of what is in its hand (unless it will have let go),
        along joint positions; None when clear."""
        held = (frozenset() if self.held is None or empty_handed
                else self.cell.assembly.group(self.held.body, tethered=False))
        return self.cell.path_collision(self.arm.side, configurations, self._carried(), clearance, held)

    def _carried(self) -> set[int]:
        """What the arm may touch on the way: the piece in the hand and the ones the sub-action
        moves, with whatever is attached to them."""
        carried: set[int] = set()
        for body in (*self.handled, *([self.held.body] if self.held is not None else [])):
            carried |= self.cell.assembly.group(body)
        return carried - self._avoiding

    def _goal_solutions(self, position: np.ndarray, rotation: np.ndarray, site: str | None) -> Iterator[np.ndarray]:
        """The arm's joint positions for a tool pose, solved from where it is and from `home` (two
        seeds find the elbow-up and elbow-down solutions a cluttered cell needs to choose from);
        the ones that are themselves clear of the cell first. The second is solved only when the
        moves to the first are not all clear or the first is not."""
        errors = []

        def solve(seed: np.ndarray) -> np.ndarray | None:
            try:
                return self.cell.ik.solve_pose(seed, self.arm.side, position, rotation, site=site)
            except MotionError as failure:
                errors.append(failure)
                return None

        home_seed = self.data.qpos.copy()
        home_seed[self.arm.qpos_adr] = self.cell.home_q(self.arm.side)
        first = solve(self.data.qpos.copy())
        first_clear = first is not None and self._hit([first]) is None
        if first_clear:
            yield first
        second = solve(home_seed)
        found = [q for q in (first, second) if q is not None]
        if len(found) == 2 and np.allclose(first, second, atol=1e-2):
            found = found[:1]
        if not found:
            raise SkillFailure("ik", str(errors[-1]))
        if first_clear:
            yield from found[1:]
        else:
            yield from sorted(found, key=lambda q: self._hit([q]) is not None)

    def _solve_or_none(self, position: np.ndarray, rotation: np.ndarray, site: str | None) -> np.ndarray | None:
        try:
            return self.cell.ik.solve_pose(self.data.qpos, self.arm.side, position, rotation, site=site)
        except MotionError:
            return None

    def move_joints(self, goal: np.ndarray) -> Skill:
        """Point-to-point joint move, directly or, where that would hit, first straight up from
        here, or by way of `home`."""
        here_p, here_r = self.arm.site_pose(self.data, self.arm.tcp_site)

        def routes() -> Iterator[list[np.ndarray]]:
            yield [goal]
            # Straight up; a hand turned over (after a hand-off) first turns back down where it is.
            for rotation in (here_r, tool_down(yaw_of(here_r))):
                via = self._solve_or_none(here_p + [0.0, 0.0, VIA_HEIGHT], rotation, None)
                if via is not None:
                    yield [via, goal]
            yield [self.cell.home_q(self.arm.side), goal]

        yield from self._move_by_first_clear(routes())

    def _move_by_first_clear(self, routes: Iterable[list[np.ndarray]]) -> Skill:
        """Follow the first route (joint positions to pass through, rest to rest) whose moves are all
        clear of the cell and the other arm."""
        limits, hit = self.limits, None
        for route in routes:
            try:
                plan = [plan_joint_move(a, b, limits) for a, b in zip([self.arm.q_ref, *route[:-1]], route)]
            except MotionError as error:
                raise SkillFailure("ik", str(error)) from None
            hit = next(filter(None, (self._hit(_samples(t)) for t in plan)), None)
            if hit is None:
                for trajectory in plan:
                    yield from self._follow(trajectory)
                return
        raise SkillFailure("collision", f"no clear move to the goal ({hit})")

    def line_to(self, position: np.ndarray, site: int | None = None, rotation: np.ndarray | None = None) -> Skill:
        """Straight line of a tool site to `position`, orientation kept (approach and retreat) or
        turned on the way to `rotation`."""
        try:
            trajectory = plan_tcp_line(self.cell.ik, self._reference_qpos(), self.arm.side, position, rotation,
                                       site=self._site_name(site), limits=self.limits)
        except MotionError as error:
            raise SkillFailure("ik", str(error)) from None
        yield from self._follow(trajectory)

    def _site_name(self, site: int | None) -> str | None:
        return None if site is None else self.model.site(site).name

    def _reference_qpos(self) -> np.ndarray:
        """The full qpos with this arm at its commanded reference (the line starts where it is told to be)."""
        qpos = self.data.qpos.copy()
        qpos[self.arm.qpos_adr] = self.arm.q_ref
        return qpos

    def twist(self, site: int, linear: np.ndarray, angular: np.ndarray, posture: np.ndarray | None = None,
              wrist_speed: float | None = None) -> None:
        """Advance the reference one step along a tool twist (world frame), by damped least squares;
        with `posture`, the arm's redundancy (7 joints for a 6-D twist) holds it near those joints,
        so that the elbow does not drift over many steps. With `wrist_speed` (rad/s), the last joint
        (the flange) turns at that speed and the others make up the rest of the twist: a screwing
        wrist turns the flange, as a robot does, instead of spreading the turn over a wrist whose
        joints 4 and 6 are nearly in line."""
        full = self.arm.site_jacobian(self.data, site)
        twist = np.concatenate([linear, angular])
        low, high = self.arm.joint_range.T
        free = np.ones(len(low), dtype=bool)
        driven = np.zeros(len(low))
        if wrist_speed is not None:
            free[-1], driven[-1] = False, wrist_speed
            twist = twist - full[:, -1] * wrist_speed
        # A joint that the step would take within LIMIT_MARGIN of its range is held, and the twist
        # solved by the others (a shoulder at its limit would otherwise lag its reference and push).
        for _ in range(2):
            jacobian = full * free
            pseudo_inverse = jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + DAMPING * np.eye(6))
            qd = pseudo_inverse @ twist
            if posture is not None:
                null_space = np.eye(len(qd)) - pseudo_inverse @ jacobian
                qd += (null_space @ (POSTURE_GAIN * (posture - self.arm.q_ref))) * free
            q_next = self.arm.q_ref + qd * self.model.opt.timestep
            blocked = ((q_next < low + LIMIT_MARGIN) & (qd < 0)) | ((q_next > high - LIMIT_MARGIN) & (qd > 0))
            if not blocked.any():
                break
            free &= ~blocked
        qd = qd * free + driven
        self.arm.command(self.data, self.arm.q_ref + qd * self.model.opt.timestep, qd)

    def wait(self, seconds: float) -> Skill:
        end = self.data.time + seconds
        while self.data.time < end:
            self.arm.hold(self.data)
            yield

    # ---- sensing -------------------------------------------------------------------------------

    def piece(self, name: str) -> int:
        return self.cell.piece_body(name, self.product, self.agent)

    def piece_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def fingers_touch(self, body: int) -> bool:
        return self.cell.touching(set(self.arm.finger_geoms), body)

    # ---- grasping ------------------------------------------------------------------------------

    def _fingers_to(self, opening: float) -> Skill:
        """Open or close the fingers at their stroke speed to a half-opening (m). Opening starts
        from where the fingers are: a squeezing setpoint past them is let go at once."""
        current = float(self.data.ctrl[self.arm.finger_actuator])
        if opening > current:
            current = max(current, float(self.data.qpos[self.arm.finger_qpos_adr]))
        step = FINGER_SPEED * self.model.opt.timestep
        while abs(current - opening) > 1e-9:
            current += float(np.clip(opening - current, -step, step))
            self.data.ctrl[self.arm.finger_actuator] = current
            self.arm.hold(self.data)
            yield
        yield from self.wait(0.05)

    def _require_held(self, body: int) -> None:
        if self.held is None or self.held.body != body:
            raise SkillFailure("dropped", f"{self.model.body(body).name} is not in the hand")

    def _held_site(self) -> int:
        """The tool site holding the piece in the hand: the fingertips or the suction cup's face."""
        return self.arm.tcp_site if self.held.mode == "fingers" else self.arm.vacuum_site

    def _open_hand(self) -> Skill:
        """Let go of the piece in the hand, whichever way it is held."""
        if self.held.mode == "fingers":
            yield from self._let_go()
        else:
            # The vacuum decays over the settle time rather than at once: the cup, pressed into the
            # face by its suction, relaxes without kicking a light piece away.
            end = self.data.time + VACUUM_SETTLE
            while self.data.time < end:
                self.data.ctrl[self.arm.vacuum_actuator] = (end - self.data.time) / VACUUM_SETTLE
                self.arm.hold(self.data)
                yield
            self.data.ctrl[self.arm.vacuum_actuator] = 0.0

    def _let_go(self) -> Skill:
        """Open the fingers just clear of the piece they hold (wide open, they could wedge against
        what surrounds it: the wall of a glass)."""
        opening = float(self.data.qpos[self.arm.finger_qpos_adr]) + RELEASE_CLEARANCE
        yield from self._fingers_to(min(opening, FINGER_OPEN))

    def _close_on(self, body: int) -> Skill:
        """Close at stroke speed until both fingers touch `body`, then squeeze with the full force."""
        step = FINGER_SPEED * self.model.opt.timestep
        while not self.fingers_touch(body):
            setpoint = float(self.data.ctrl[self.arm.finger_actuator]) - step
            if setpoint < 0.0:
                raise SkillFailure("grasp missed", f"fingers closed without touching {self.model.body(body).name}")
            self.data.ctrl[self.arm.finger_actuator] = setpoint
            self.arm.hold(self.data)
            yield
        # Past the contact by force/kp: the 20 N of the servo (facts SG), 10 N on each finger.
        kp = self.model.actuator_gainprm[self.arm.finger_actuator, 0]
        force = self.model.actuator_forcerange[self.arm.finger_actuator, 1]
        self.data.ctrl[self.arm.finger_actuator] = self.data.qpos[self.arm.finger_qpos_adr] - force / kp
        yield from self.wait(0.1)

    def _lift_and_check(self, body: int, site: int, height: float = LIFT) -> Skill:
        before = self.data.xpos[body, 2]
        position, _ = self.arm.site_pose(self.data, site)
        yield from self.line_to(position + [0.0, 0.0, height], site=site)
        if self.data.xpos[body, 2] - before < LIFT_FOLLOW_FRACTION * height:
            raise SkillFailure("grasp missed", f"{self.model.body(body).name} did not follow the lift")

    def _check_present(self, body: int, expected: str | None) -> None:
        """A piece that should be at a frame (its warehouse cell) and is not there is missing."""
        if expected is None:
            return
        position, _ = self.cell.frame(expected, self.product, self.agent)
        distance = float(np.linalg.norm(self.data.xpos[body] - position))
        if distance > MISSING_DISTANCE:
            raise SkillFailure("missing piece", f"{self.model.body(body).name} is not at {expected} "
                                                f"(it is {distance * 1e3:.0f} mm away)")

    def finger_pick(self, piece: str, grasp_height: float = DEFAULT_GRASP_HEIGHT,
                    yaw: float | None = None, offset: float = 0.0, lift: float = LIFT,
                    **where: str) -> Skill:
        """Fingers straddle the piece's axis (or, `offset` from it along the fingers' opening, a
        wall: the rim of a glass), tips `grasp_height` above its bottom; close; lift it `lift`
        (over whatever stands around it). With `from`, the piece must be at that frame."""
        body = self.piece(piece)
        self._check_present(body, where.get("from"))
        position, rotation = self.piece_pose(body)
        tool = tool_down(np.radians(yaw) if yaw is not None else self.cell.pick_yaw(self.arm.side, piece))
        grasp = position + rotation[:, 2] * grasp_height + tool[:, 0] * offset
        yield from self._fingers_to(FINGER_OPEN)
        yield from self.move_to(grasp + [0.0, 0.0, CLEARANCE], tool, avoiding=body)
        yield from self.line_to(grasp)
        yield from self._close_on(body)
        self.held = Held(body, "fingers")
        yield from self._lift_and_check(body, self.arm.tcp_site, lift)

    def _stroke(self, extended: bool) -> Skill:
        """Extend the suction cup for vacuum work, or retract it behind the fingertips."""
        goal = VACUUM_EXTENDED if extended else VACUUM_RETRACTED
        self.data.ctrl[self.arm.stroke_actuator] = goal
        end = self.data.time + STROKE_TIMEOUT
        while abs(self.data.qpos[self.arm.stroke_qpos_adr] - goal) > STROKE_TOLERANCE:
            if self.data.time > end:
                raise SkillFailure("timeout", f"the {self.arm.side} suction cup did not reach its stroke's end")
            self.arm.hold(self.data)
            yield

    def vacuum_pick(self, piece: str, at: str | None = None, offset: tuple[float, float] = (0.0, 0.0),
                    pull: float = 0.0, lift: bool = True, **where: str) -> Skill:
        """The pad on a face of the piece (the frame `at`, or its top), at `offset` from the
        frame's origin in the piece's plane; vacuum on; lift. With `pull`, the piece is first slid
        that far along the face's normal on what it stands on (out from under a press);
        without `lift` it stays there, held. With `from`, the piece must be at that frame."""
        body = self.piece(piece)
        self._check_present(body, where.get("from"))
        position, rotation = self.cell.frame(at, self.product, self.agent) if at else self.piece_pose(body)
        height = 0.0 if at else self.cell.piece_height(piece)
        face = position + rotation @ np.array([*offset, height])
        normal = rotation[:, 2]
        site = self.arm.vacuum_site
        yield from self._stroke(extended=True)
        if normal[2] > FACING_UP:
            tools = [tool_down(self.cell.pick_yaw(self.arm.side, piece))]
        else:  # a side face: approached along its normal, the fingers up or down, whichever reaches
            tools = [tool_facing(normal, roll_up=True), tool_facing(normal, roll_up=False)]
        name = self.model.site(site).name
        approaches = [(t, self._solve_or_none(face + normal * CLEARANCE, t, name)) for t in tools]
        # The ones whose approach pose is itself clear of the cell first (the hand beside the cup
        # may be on either side of it).
        reachable = [t for t, q in sorted((a for a in approaches if a[1] is not None),
                                          key=lambda a: self._hit([a[1]]) is not None)]
        if not reachable:
            raise SkillFailure("ik", f"{self.arm.side} arm: no IK solution for the pad facing "
                                     f"{self.model.body(body).name} at {np.round(face, 4).tolist()}")
        yield from self.move_to(face + normal * CLEARANCE, reachable[0], site=site, away=normal, avoiding=body)
        # Onto the face with the vacuum on: the cup seals within its reach (the pad's contact margin)
        # and draws on a piece that its touch would push away (a glass sliding on a press's bed).
        self.data.ctrl[self.arm.vacuum_actuator] = 1.0
        yield from self.line_to(face, site=site)
        yield from self.wait(VACUUM_SETTLE)
        self.held = Held(body, "vacuum")
        if pull:
            # The compliant cup stretches as it drags the piece: the line is extended by what the
            # piece lagged, until the piece itself has come the whole way.
            start = self.data.xpos[body].copy()
            for _ in range(PULL_TRIES):
                lagged = pull - float((self.data.xpos[body] - start) @ normal)
                if lagged < PULL_TOLERANCE:
                    break
                position, _ = self.arm.site_pose(self.data, site)
                yield from self.line_to(position + normal * lagged, site=site)
            else:
                raise SkillFailure("dropped", f"{self.model.body(body).name} slid {(pull - lagged) * 1e3:.0f} mm "
                                              f"of {pull * 1e3:.0f} mm")
        if lift:
            yield from self._lift_and_check(body, site)

    def release(self, retreat: list[float] | None = None) -> Skill:
        """Let go of the held piece where it is; back off along the tool's axis, and by `retreat`
        (m, world frame: out of the other arm's way in a hand-off) before the piece counts as free."""
        if self.held is None:
            raise SkillFailure("dropped", "nothing in the hand to release")
        site = self._held_site()
        yield from self._open_hand()
        if self.held.mode == "vacuum":
            # The cup draws back from the piece before the arm moves (a hand turned over, under the
            # piece, must not drop its elbow onto what is below).
            yield from self._stroke(extended=False)
        # From where the site is now: the drawn-back cup's face is 50 mm behind where it held.
        position, rotation = self.arm.site_pose(self.data, site)
        backed_off = position - rotation[:, 2] * RELEASE_BACKOFF
        yield from self.line_to(backed_off, site=site)
        if retreat is not None:
            yield from self.line_to(backed_off + np.asarray(retreat, dtype=float), site=site)
        # Only now, backed off, is the piece free for the other arm (a hand-off waits on it).
        self.held = None
        self.cell.presented[self.arm.side] = None

    def place(self, piece: str, at: str, yaw: float | None = None, release_height: float = 0.002,
              by: str | None = None, height: float = 0.0, flipped: bool = False,
              approach: float = LIFT, settle_above: float = 0.0, frame_yaw: float | None = None) -> Skill:
        """Carry the held piece over a frame and let go `release_height` above it.

        The piece `by` (the held one by default; another of the held, attached group otherwise) ends
        with its origin `height` over the frame, upright along the frame's z and turned to `yaw`
        (degrees from world x), or `frame_yaw` (degrees from the frame's x: a frame per product that
        says which way its piece must face), or as it is held. The arm comes `approach` above the
        release, waits for the piece to settle in the hand (a suction cup is compliant) and aims the
        last, straight line down from there; with `settle_above`, it stops that high above the
        release, waits and aims again (a piece held off its axis swings on the long way down).
        """
        body = self.piece(piece)
        self._require_held(body)
        if frame_yaw is not None:
            yaw = np.degrees(yaw_of(self.cell.frame(at, self.product, self.agent)[1])) + frame_yaw
        placed = self.piece(by) if by else body
        site = self._held_site()
        release, release_r = self._release_pose(placed, site, at, yaw, height + release_height, flipped)
        yield from self.move_to(release + [0.0, 0.0, approach], release_r, site=site)
        for above in ([settle_above] if settle_above else []) + [0.0]:
            yield from self._settle_in_hand(placed)
            # Aimed in tilt too (its yaw as the move turned it): a piece that settled tilted in the
            # hand, held far from its base (a glass on its foot by the rim), would land millimetres off.
            release, release_r = self._release_pose(placed, site, at, None, height + release_height, flipped)
            yield from self.line_to(release + [0.0, 0.0, above], site=site, rotation=release_r)
        yield from self._open_hand()
        self.held = None
        yield from self.line_to(release + [0.0, 0.0, CLEARANCE], site=site)
        if site == self.arm.vacuum_site:
            yield from self._stroke(extended=False)

    def _tool_for(self, body: int, site: int, target_p: np.ndarray,
                  target_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pose of tool `site` that brings piece `body` to a target pose, the piece sitting in the
        hand as it does now."""
        piece_p, piece_r = self.piece_pose(body)
        tool_p, tool_r = self.arm.site_pose(self.data, site)
        return target_p + target_r @ (piece_r.T @ (tool_p - piece_p)), target_r @ (piece_r.T @ tool_r)

    def _release_pose(self, placed: int, site: int, at: str, yaw: float | None,
                      height: float, flipped: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The tool pose that puts `placed` `height` over frame `at`, from how it sits in the hand now."""
        frame_p, frame_r = self.cell.frame(at, self.product, self.agent)
        return self._tool_for(placed, site, frame_p + frame_r[:, 2] * height,
                              upright_on(frame_r, self.piece_pose(placed)[1], yaw, flipped))

    def _settle_in_hand(self, body: int, timeout: float = 0.5) -> Skill:
        end = self.data.time + timeout
        while not self.cell.at_rest(body) and self.data.time < end:
            self.arm.hold(self.data)
            yield

    # ---- contact work --------------------------------------------------------------------------

    def press(self, at: str, force: float, attaches: list[str], tool: str = "fingers",
              offset: tuple[float, float] = (0.0, 0.0)) -> Skill:
        """Press down on a frame until the contact force holds at `force` and the pair attaches."""
        site = self.arm.tcp_site if tool == "fingers" else self.arm.vacuum_site
        frame_p, _ = self.cell.frame(at, self.product, self.agent)
        point = frame_p + [*offset, 0.0]
        _, current_r = self.arm.site_pose(self.data, site)
        if tool == "fingers":
            yield from self._fingers_to(0.0)
        else:
            yield from self._stroke(extended=True)
        yield from self.move_to(point + [0.0, 0.0, CLEARANCE], tool_down(yaw_of(current_r)), site=site)
        yield from self.line_to(point + [0.0, 0.0, 0.01], site=site)
        child, parent = (self.piece(name) for name in attaches)
        start, held_since, touched, measured = self.data.time, None, False, 0.0
        smoothing = min(self.model.opt.timestep / PRESS_FORCE_FILTER_S, 1.0)
        while True:
            measured += smoothing * (self.cell.contact_force(self.arm.bodies, None) - measured)
            # A guarded move until the force builds (a lever first travels against its spring),
            # then the admittance law on the contact force.
            touched = touched or measured > 0.5 * force
            speed = (float(np.clip(PRESS_ADMITTANCE * (force - measured), -PRESS_MAX_SPEED, PRESS_MAX_SPEED))
                     if touched else PRESS_MAX_SPEED)
            self.twist(site, np.array([0.0, 0.0, -speed]), np.zeros(3))
            yield
            within = abs(measured - force) <= 0.1 * force
            held_since = (held_since or self.data.time) if within else None
            if held_since is not None and self.data.time - held_since >= PRESS_HOLD \
                    and self.cell.assembly.is_attached(child, parent):
                break
            if self.data.time - start > PRESS_TIMEOUT:
                if held_since is None:
                    raise SkillFailure("force never reached", f"{measured:.1f} N of {force:.0f} N on {at}")
                raise SkillFailure("not attached", f"{attaches[0]} did not attach to {attaches[1]}")
        position, _ = self.arm.site_pose(self.data, site)
        yield from self.line_to(position + [0.0, 0.0, CLEARANCE], site=site)
        if tool == "fingers":
            yield from self._fingers_to(FINGER_HOME)
        else:
            yield from self._stroke(extended=False)

    def screw(self, piece: str, thread: str) -> Skill:
        """Set the held piece on the thread's start, coaxial, and turn it home by wrist strokes
        (clockwise seen along the thread: a right-hand thread), following the pitch down and
        regrasping after each stroke, until the thread reaches its end."""
        body = self.piece(piece)
        carrier = self.cell.thread_name(thread, self.product)
        spec = self.cell.assembly.threads[carrier]
        self._require_held(body)
        goal, goal_r = self._thread_start_tool_pose(body, carrier)
        yield from self.move_to(goal + [0.0, 0.0, CLEARANCE], goal_r)
        yield from self._elbow_with_room()
        # Aimed again once the piece has settled in the fingers, as a place is.
        yield from self._settle_in_hand(body)
        goal, _ = self._thread_start_tool_pose(body, carrier)
        yield from self.line_to(goal)
        posture = self.arm.q_ref.copy()
        # Where the thread's axis is as the screwing starts: the twist is corrected towards it, so
        # that what the integrated twist drifts (joints held at their limits leave the others short
        # of the twist) does not push the threaded pieces across their seat.
        anchor = self.data.xpos[spec.carrier].copy()
        seated = False
        # The flange turns the piece: its joint's axis is the tool's, along or against the thread's.
        axis = self.data.xmat[spec.carrier].reshape(3, 3)[:, 2]
        flange_sense = np.sign(self.arm.site_jacobian(self.data, self.arm.tcp_site)[3:, -1] @ axis)
        flange_low, flange_high = self.model.jnt_range[self.arm.joint_ids[-1]] + [LIMIT_MARGIN, -LIMIT_MARGIN]
        for _ in range(SCREW_MAX_STROKES):
            turned = 0.0
            # Where along the axis the fingers hold the piece: they go down the thread with it.
            grasp_depth = (self.data.site_xpos[self.arm.tcp_site] - self.data.xpos[spec.carrier]) @ axis
            window_end = self.data.time + SCREW_STALL_WINDOW
            window_progress = self.cell.assembly.thread_progress(carrier, self.data)
            # A stroke ends where the flange would run out of its range (the next starts a stroke back).
            while turned < SCREW_STROKE and flange_low < self.arm.q_ref[-1] + flange_sense * 0.01 < flange_high:
                # Turned until tight: to the thread's end, or home and no longer advancing (the piece
                # seated on its face).
                progress = self.cell.assembly.thread_progress(carrier, self.data)
                if progress >= SCREW_TIGHT:
                    seated = True
                    break
                if self.data.time >= window_end:
                    stalled = progress - window_progress < SCREW_STALL_PROGRESS
                    if stalled and self.cell.assembly.is_home(carrier, self.data):
                        seated = True
                        break
                    window_end, window_progress = self.data.time + SCREW_STALL_WINDOW, progress
                # Screwing turns the piece about the carrier's z, and it advances along that axis
                # (into the threaded piece) by the pitch per turn.
                axis = self.data.xmat[spec.carrier].reshape(3, 3)[:, 2]
                spin = axis * SCREW_SPEED
                # About the thread's axis, not the TCP's: a grasp a little off-centre must not drag
                # the threaded piece round in a circle.
                lever = self.data.site_xpos[self.arm.tcp_site] - self.data.xpos[spec.carrier]
                drift = anchor - self.data.xpos[spec.carrier]
                drift += (grasp_depth - lever @ axis - drift @ axis) * axis
                self.twist(self.arm.tcp_site, axis * spec.pitch * SCREW_SPEED / (2 * np.pi) + np.cross(spin, lever)
                           + SCREW_HOLD_GAIN * drift, spin, posture, wrist_speed=flange_sense * SCREW_SPEED)
                turned += SCREW_SPEED * self.model.opt.timestep
                yield
            if not self.cell.assembly.is_engaged(carrier, self.data):
                raise SkillFailure("thread not engaged", f"{self.model.body(body).name} did not catch on {thread}")
            if seated:
                # The arm stops pushing (its reference where it is) before the fingers let go, so that
                # the piece, pressed on its seat, does not spring back up the thread.
                self.arm.command(self.data, self.arm.q(self.data))
            # Wide open: the fingers turn back round the piece without dragging it, even off its axis.
            yield from self._fingers_to(FINGER_OPEN)
            self.held = None
            if seated:
                break
            # The wrist alone turns back over the released piece (the TCP is on its axis: the
            # open fingers turn about the piece without pushing it) and takes it again.
            turned_back = self.arm.q_ref.copy()
            turned_back[-1] = np.clip(turned_back[-1] - flange_sense * SCREW_STROKE, flange_low, flange_high)
            yield from self._move_by_first_clear([[turned_back]])
            # Over the piece's axis again (the thread has centred it on its own), then take it.
            tcp = self.data.site_xpos[self.arm.tcp_site].copy()
            off_axis = tcp - self.data.xpos[body]
            off_axis -= (off_axis @ axis) * axis
            if np.linalg.norm(off_axis) >= MIN_LINE_LENGTH_M:  # less, the closing fingers centre it
                yield from self.line_to(tcp - off_axis)
            yield from self._close_on(body)
            self.held = Held(body, "fingers")
        else:
            raise SkillFailure("timeout", f"{thread} not at its end after {SCREW_MAX_STROKES} strokes")
        position, _ = self.arm.site_pose(self.data, self.arm.tcp_site)
        yield from self.line_to(position + [0.0, 0.0, CLEARANCE])

    def _elbow_with_room(self) -> Skill:
        """At the same tool pose, the elbow turned (the arm's redundancy) so that no joint but the
        flange is within JOINT_ROOM of its limit, where IK finds such a pose: screwing drives the
        shoulder, and a joint held at its limit leaves the others short of the twist."""
        low, high = self.arm.joint_range.T

        def room(q: np.ndarray) -> float:
            return float(np.minimum(q - low, high - q)[:-1].min())

        if room(self.arm.q_ref) >= JOINT_ROOM:
            return
        seed = self.data.qpos.copy()
        seed[self.arm.qpos_adr] = np.clip(self.arm.q_ref, low + JOINT_ROOM, high - JOINT_ROOM)
        position, rotation = self.arm.site_pose(self.data, self.arm.tcp_site)
        try:
            roomier = self.cell.ik.solve_pose(seed, self.arm.side, position, rotation)
        except MotionError:
            return
        if room(roomier) <= room(self.arm.q_ref):
            return
        try:
            yield from self._move_by_first_clear([[roomier]])
        except SkillFailure:
            return  # no clear way there: screwing from where it is

    def _thread_start_tool_pose(self, body: int, carrier: str) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose that sets the held piece on the thread's start, from how it sits in the hand."""
        return self._tool_for(body, self.arm.tcp_site, *self.cell.assembly.thread_start_pose(carrier, self.data))

    def present(self, piece: str, at: str, flipped: bool = False) -> Skill:
        """Hold the piece out at a frame (its origin there, upright or turned over): a hand-off."""
        body = self.piece(piece)
        self._require_held(body)
        site = self._held_site()
        position, rotation = self._release_pose(body, site, at, None, 0.0, flipped)
        # Any turn about the frame's axis will do: the one whose arm stays highest over the cell,
        # among those from which the arm can go straight home once it has let go.
        frame_z = self.cell.frame(at, self.product, self.agent)[1][:, 2]
        candidates = []
        for turn in np.radians(np.arange(0.0, 360.0, 45.0)):
            turned = _about(frame_z, turn) @ rotation
            q = self._solve_or_none(position, turned, self.model.site(site).name)
            # Held out, the arm is pushed on by the other one: it keeps more room to the cell.
            if q is None or self._hit([q], clearance=HOLD_OUT_CLEARANCE) is not None:
                continue
            back = plan_joint_move(q, self.cell.home_q(self.arm.side), self.limits)
            if self._hit(_samples(back), empty_handed=True) is None:
                candidates.append((self.cell.lowest_link(self.arm.side, q), turned))
        if not candidates:
            raise SkillFailure("ik", f"{self.arm.side} arm cannot hold {self.model.body(body).name} out at {at}")
        yield from self.move_to(position, max(candidates, key=lambda c: c[0])[1], site=site)
        yield from self._settle_in_hand(body)
        self.cell.presented[self.arm.side] = body

    def wait_for(self, attached: list[str] | None = None, held_by: str | None = None,
                 released_by: str | None = None, idle: str | None = None, presented_by: str | None = None,
                 timeout: float = 30.0) -> Skill:
        """Hold still until the other arm has attached a pair, taken what this arm holds, let go of
        it, held a piece out for this one, or finished its steps and gone home (the hand-offs of a
        bimanual sub-action)."""
        side = self.cell.agents.side

        def done() -> bool:
            if idle is not None:
                return not self.cell.busy.get(idle, False)
            if presented_by is not None:
                return self.cell.presented.get(side(presented_by)) is not None
            if held_by is not None:
                return self.held is not None and self.cell.holding.get(side(held_by)) in \
                    self.cell.assembly.group(self.held.body)
            if released_by is not None:
                return self.cell.holding.get(side(released_by)) is None
            child, parent = (self.piece(name) for name in attached)
            return self.cell.assembly.is_attached(child, parent)

        start = self.data.time
        while not done():
            if self.data.time - start > timeout:
                raise SkillFailure("timeout", f"waited {timeout:.0f} s for "
                                              f"{attached or held_by or released_by or idle or presented_by}")
            self.arm.hold(self.data)
            yield

    def home(self) -> Skill:
        """Back to `home`, fingers at their home opening, vacuum off, at rest."""
        self.data.ctrl[self.arm.vacuum_actuator] = 0.0
        yield from self.move_joints(self.cell.home_q(self.arm.side))
        yield from self._fingers_to(FINGER_HOME)

    def run(self, steps: tuple[Step, ...]) -> Skill:
        """Interpret a sub-action's steps, then return home (every sub-action ends at home)."""
        self.cell.busy[self.agent] = True
        try:
            for step in steps:
                yield from getattr(self, step.primitive)(**step.args)
            yield from self.home()
        finally:
            self.cell.busy[self.agent] = False
