"""Controllers of one arm, run once per control tick: each is a generator that writes the arm's
commands for the coming control period (`control_period`, several physics steps: the commands are
held through them, as a robot controller's are between two references) and yields, and the
executor steps the physics for every arm at once. An open-loop stretch (a timed trajectory, a hold,
a finger stroke, a wait on a condition) yields its commands for every tick of it at once
(cell/ahead.py).

Following a timed trajectory, a tool twist by differential kinematics, the fingers and the suction
cup, holding still, the press's guarded move and admittance law on the contact force (physics.md),
and the wrist strokes that turn a piece on a thread. They move the arm only through its reference
(`Arm.command`, `Arm.hold`); what to do and whether it worked is the primitives' (cell/skills.py).
"""

from collections.abc import Callable, Generator

import mujoco
import numpy as np

from cell.ahead import WAIT_PLAN_TICKS, Ahead, Skill, hold, rows_left, ticks_while
from cell.arm import Arm
from cell.assembly import Assembly
from cell.failures import SkillFailure
from cell.motion import JointTrajectory, control_period
from cell.reach import VACUUM_EXTENDED, VACUUM_RETRACTED

# Fingers: stroke speed of the Smart Gripper (25 mm/s, facts SG) and the squeeze once in contact.
FINGER_SPEED = 0.025
FINGER_OPEN = 0.025
FINGER_HOME = 0.0125
# Fingers letting go open this much (per finger) beyond the piece.
RELEASE_CLEARANCE = 0.003
# The time the vacuum takes to seal on a face, and to decay as it lets go.
VACUUM_SETTLE = 0.1
STROKE_TOLERANCE = 0.0005
STROKE_TIMEOUT = 1.0
# Twist: damping of the least squares, the room (rad) a moved joint keeps inside its range, and the
# pull (1/s) of the null-space posture term.
DAMPING = 1e-4
LIMIT_MARGIN = np.radians(1.0)
POSTURE_GAIN = 2.0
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
# Screwing by wrist strokes (§4.1: the YuMi screws by turning its wrist and regrasping). The flange
# (axis 6) turns ±229° at up to 400°/s (DS, facts/yumi.md): a stroke runs to the end of that range
# (450° less the margins) or until the thread is tight, at 5 rad/s (286°/s: at 6 the small cap slips
# in the fingers, 0.78 of a turn for the range's 1.24 against 0.81 at 5 and 0.82 at 4.5).
SCREW_STROKE = np.radians(450.0)
SCREW_SPEED = 5.0  # rad/s of the wrist during a stroke
# A regrasp turns back what the thread still needs and this much more (its stall at home included).
SCREW_TURN_BACK_MARGIN = np.radians(30.0)
# A thread is turned tight: to this fraction of its travel, or home and advancing less than
# SCREW_STALL_PROGRESS of its travel in SCREW_STALL_WINDOW (seated on its face).
SCREW_TIGHT = 0.98
SCREW_STALL_PROGRESS = 0.002
SCREW_STALL_WINDOW = 0.1
# Pull (1/s) of a screwing wrist back onto the thread's axis where the screwing started.
SCREW_HOLD_GAIN = 10.0


# ---- the arm ---------------------------------------------------------------------------------


def follow(arm: Arm, data: mujoco.MjData, trajectory: JointTrajectory) -> Skill:
    """Track a timed trajectory from now to its end (velocity feed-forward on the way), then its
    end point for one more tick: planned ahead."""
    start = data.time
    elapsed = [t - start for t in ticks_while(arm.model, data, lambda t: t - start < trajectory.duration)]
    q, qd = trajectory.sample_many(np.array(elapsed))
    end, _ = trajectory.sample(trajectory.duration)
    yield Ahead(len(q) + 1, arm, np.vstack([q, end]), arm.actuators, np.vstack([q + arm.feed_forward * qd, end]))


def twist_step(arm: Arm, data: mujoco.MjData, site: int, linear: np.ndarray, angular: np.ndarray,
               posture: np.ndarray | None = None, wrist_speed: float | None = None) -> None:
    """Advance the reference one step along a tool twist (world frame), by damped least squares;
    with `posture`, the arm's redundancy (7 joints for a 6-D twist) holds it near those joints,
    so that the elbow does not drift over many steps. With `wrist_speed` (rad/s), the last joint
    (the flange) turns at that speed and the others make up the rest of the twist: a screwing
    wrist turns the flange, as a robot does, instead of spreading the turn over a wrist whose
    joints 4 and 6 are nearly in line."""
    full = arm.site_jacobian(data, site)
    twist = np.concatenate([linear, angular])
    low, high = arm.joint_range.T
    free = np.ones(len(low), dtype=bool)
    driven = np.zeros(len(low))
    if wrist_speed is not None:
        free[-1], driven[-1] = False, wrist_speed
        twist = twist - full[:, -1] * wrist_speed
    dt = control_period(arm.model)
    # A joint that the step would take within LIMIT_MARGIN of its range is held, and the twist
    # solved by the others (a shoulder at its limit would otherwise lag its reference and push).
    for _ in range(2):
        jacobian = full * free
        pseudo_inverse = jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + DAMPING * np.eye(6))
        qd = pseudo_inverse @ twist
        if posture is not None:
            null_space = np.eye(len(qd)) - pseudo_inverse @ jacobian
            qd += (null_space @ (POSTURE_GAIN * (posture - arm.q_ref))) * free
        q_next = arm.q_ref + qd * dt
        blocked = ((q_next < low + LIMIT_MARGIN) & (qd < 0)) | ((q_next > high - LIMIT_MARGIN) & (qd > 0))
        if not blocked.any():
            break
        free &= ~blocked
    qd = qd * free + driven
    arm.command(data, arm.q_ref + qd * dt, qd)


def hold_for(arm: Arm, data: mujoco.MjData, seconds: float) -> Skill:
    """Hold still for a time: planned ahead."""
    end = data.time + seconds
    ticks = len(ticks_while(arm.model, data, lambda t: t < end))
    if ticks:
        yield hold(arm, ticks)


def _hold_while(arm: Arm, data: mujoco.MjData, done: Callable[[], bool], within: Callable[[float], bool],
                timeout: str | None = None) -> Skill:
    """Hold still until `done()`, in the ticks whose time is `within` the wait: planned ahead,
    `done()` tested at each tick. Past them, a "timeout" failure with the detail `timeout`, or
    (None) the end of the wait."""
    while not done():
        ticks = len(ticks_while(arm.model, data, within, WAIT_PLAN_TICKS))
        if not ticks:
            if timeout is None:
                return
            raise SkillFailure("timeout", timeout)
        yield hold(arm, ticks, until=done)


def hold_until_still(arm: Arm, data: mujoco.MjData, still: Callable[[], bool], timeout: float) -> Skill:
    """Hold still until `still()` (a piece settled in the hand), or at most `timeout` s."""
    end = data.time + timeout
    yield from _hold_while(arm, data, still, lambda t: t < end)


def hold_until(arm: Arm, data: mujoco.MjData, done: Callable[[], bool], timeout: float, waiting_for: str) -> Skill:
    """Hold still until `done()` (the other arm's part of a hand-off); after `timeout` s, a failure."""
    start = data.time
    yield from _hold_while(arm, data, done, lambda t: not t - start > timeout,
                           f"waited {timeout:.0f} s for {waiting_for}")


# ---- the hand --------------------------------------------------------------------------------


def fingers_to(arm: Arm, data: mujoco.MjData, opening: float) -> Skill:
    """Open or close the fingers at their stroke speed to a half-opening (m). Opening starts
    from where the fingers are: a squeezing setpoint past them is let go at once."""
    current = float(data.ctrl[arm.finger_actuator])
    if opening > current:
        current = max(current, float(data.qpos[arm.finger_qpos_adr]))
    step = FINGER_SPEED * control_period(arm.model)
    openings = []  # the stroke, tick by tick, planned ahead with the arm held
    while abs(current - opening) > 1e-9:
        current += min(max(opening - current, -step), step)
        openings.append(current)
    if openings:
        yield hold(arm, len(openings), actuators=(arm.finger_actuator,), values=np.array(openings))
    yield from hold_for(arm, data, 0.05)


class _Running:
    """One of the skills `alongside` runs: its commands planned ahead and the next row of them, or
    `closed` where it wrote this tick's commands itself; `done` once it has ended."""

    def __init__(self, skill: Skill) -> None:
        self.skill, self.plan, self.row, self.closed, self.done = skill, None, 0, False, False

    @property
    def left(self) -> int:
        return rows_left(self.plan, self.row)

    @property
    def conditional(self) -> bool:
        """Whether the rows left may be cut short by the plan's `until()`: they go one tick at a time."""
        return self.plan is not None and self.plan.until is not None

    def advance(self) -> None:
        """Run the skill on to its next commands where none of this tick are planned."""
        self.closed = False
        if self.done or self.left:
            return
        try:
            self.plan, self.row = next(self.skill), 0
        except StopIteration:
            self.plan, self.done = None, True
            return
        self.closed = self.plan is None


def alongside(arm: Arm, data: mujoco.MjData, motion: Skill, hand: Skill) -> Skill:
    """Run a hand's controller (the fingers or the cup) and an arm's motion in the same control
    ticks, until both end: the hand's commands first, so that the motion's arm command stands (a
    robot program opens or closes its gripper on the way, not after the move). Of the hand's
    commands only its own actuators' are taken (its plan holds the arm where it was when it began);
    once the motion has ended, the arm holds where the motion left it. Where both have planned
    their commands ahead (`Ahead`, unconditionally), they go on planned together, as far as both have."""
    hand_run, motion_run = _Running(hand), _Running(motion)
    while True:
        hand_run.advance()
        motion_run.advance()
        if hand_run.done and motion_run.done:
            return
        if not (hand_run.closed or motion_run.closed) and hand_run.done:
            # The motion's plan, as it is (cut short where its until() says).
            plan, rows = motion_run.plan, slice(motion_run.row, motion_run.plan.ticks)
            motion_run.row = plan.ticks
            yield Ahead(rows.stop - rows.start, arm, plan.q_ref[rows], plan.actuators, plan.ctrl[rows],
                        until=plan.until)
            continue
        if hand_run.closed or motion_run.closed or hand_run.conditional or motion_run.conditional:
            # One tick: each planned row written in turn after what the closed one wrote itself.
            for run in (hand_run, motion_run):
                if run.left:
                    _write_row(arm, data, run, own_only=run is hand_run)
            yield
            continue
        own = ~np.isin(hand_run.plan.actuators, arm.actuators)
        ticks = hand_run.left if motion_run.done else min(hand_run.left, motion_run.left)
        hand_rows = hand_run.plan.ctrl[hand_run.row:hand_run.row + ticks, own]
        if motion_run.done:  # the arm held where it is, the hand's own actuators as planned
            commands = hold(arm, ticks, actuators=tuple(hand_run.plan.actuators[own]), values=hand_rows)
        else:
            plan, rows = motion_run.plan, slice(motion_run.row, motion_run.row + ticks)
            motion_run.row += ticks
            commands = Ahead(ticks, arm, plan.q_ref[rows], np.append(plan.actuators, hand_run.plan.actuators[own]),
                             np.column_stack([plan.ctrl[rows], hand_rows]))
        hand_run.row += ticks
        yield commands


def _write_row(arm: Arm, data: mujoco.MjData, run: _Running, own_only: bool) -> None:
    """Write the next planned row of `run`: only its actuators that are not the arm's (`own_only`:
    the hand's), or the whole row (the motion's)."""
    plan = run.plan
    if own_only:
        own = ~np.isin(plan.actuators, arm.actuators)
        data.ctrl[plan.actuators[own]] = plan.ctrl[run.row, own]
    else:
        plan.write(data, run.row)
    run.row += 1


def close_on(arm: Arm, data: mujoco.MjData, touching: Callable[[], bool], piece: str) -> Skill:
    """Close at stroke speed until both fingers touch the piece (`touching()`), then squeeze with
    the full force."""
    step = FINGER_SPEED * control_period(arm.model)
    while not touching():
        # The closing set points to the fingers' end, planned ahead, `touching()` tested at each tick.
        setpoints, setpoint = [], float(data.ctrl[arm.finger_actuator]) - step
        while setpoint >= 0.0 and len(setpoints) < WAIT_PLAN_TICKS:
            setpoints.append(setpoint)
            setpoint -= step
        if not setpoints:
            raise SkillFailure("grasp missed", f"fingers closed without touching {piece}")
        yield hold(arm, len(setpoints), until=touching, actuators=(arm.finger_actuator,), values=np.array(setpoints))
    # Past the contact by force/kp: the 20 N of the servo (facts SG), 10 N on each finger.
    kp = arm.model.actuator_gainprm[arm.finger_actuator, 0]
    force = arm.model.actuator_forcerange[arm.finger_actuator, 1]
    data.ctrl[arm.finger_actuator] = data.qpos[arm.finger_qpos_adr] - force / kp
    yield from hold_for(arm, data, 0.1)


def let_go(arm: Arm, data: mujoco.MjData) -> Skill:
    """Open the fingers just clear of the piece they hold (wide open, they could wedge against
    what surrounds it: the wall of a glass)."""
    opening = float(data.qpos[arm.finger_qpos_adr]) + RELEASE_CLEARANCE
    yield from fingers_to(arm, data, min(opening, FINGER_OPEN))


def stroke(arm: Arm, data: mujoco.MjData, extended: bool) -> Skill:
    """Extend the suction cup for vacuum work, or retract it behind the fingertips."""
    goal = VACUUM_EXTENDED if extended else VACUUM_RETRACTED
    data.ctrl[arm.stroke_actuator] = goal
    end = data.time + STROKE_TIMEOUT

    yield from _hold_while(arm, data, lambda: abs(data.qpos[arm.stroke_qpos_adr] - goal) <= STROKE_TOLERANCE,
                           lambda t: not t > end, f"the {arm.side} suction cup did not reach its stroke's end")


def open_hand(arm: Arm, data: mujoco.MjData, mode: str) -> Skill:
    """Let go of the piece in the hand, held by the fingers or (`mode` "vacuum") by the cup."""
    if mode == "fingers":
        yield from let_go(arm, data)
        return
    # The vacuum decays over the settle time rather than at once: the cup, pressed into the face by
    # its suction, relaxes without kicking a light piece away.
    end = data.time + VACUUM_SETTLE
    decay = [(end - t) / VACUUM_SETTLE for t in ticks_while(arm.model, data, lambda t: t < end)]
    if decay:
        yield hold(arm, len(decay), actuators=(arm.vacuum_actuator,), values=np.array(decay))
    data.ctrl[arm.vacuum_actuator] = 0.0


# ---- contact work ----------------------------------------------------------------------------


def press_down(arm: Arm, data: mujoco.MjData, site: int, force: float, contact_force: Callable[[], float],
               attached: Callable[[], bool], at: str, pair: list[str],
               on_contact: Callable[[], None] = lambda: None) -> Skill:
    """Push tool `site` down until the contact force (`contact_force()`, low-passed) has held within
    10 % of `force` for PRESS_HOLD and the pair has `attached()`; `at` and `pair` name them in a
    failure. `on_contact()` is called once the guarded move has met the force (the rest is the hold)."""
    start, held_since, touched, measured = data.time, None, False, 0.0
    smoothing = min(control_period(arm.model) / PRESS_FORCE_FILTER_S, 1.0)
    while True:
        measured += smoothing * (contact_force() - measured)
        # A guarded move until the force builds (a lever first travels against its spring),
        # then the admittance law on the contact force.
        if not touched and measured > 0.5 * force:
            touched = True
            on_contact()
        speed = (float(np.clip(PRESS_ADMITTANCE * (force - measured), -PRESS_MAX_SPEED, PRESS_MAX_SPEED))
                 if touched else PRESS_MAX_SPEED)
        twist_step(arm, data, site, np.array([0.0, 0.0, -speed]), np.zeros(3))
        yield
        within = abs(measured - force) <= 0.1 * force
        held_since = (held_since or data.time) if within else None
        if held_since is not None and data.time - held_since >= PRESS_HOLD and attached():
            return
        if data.time - start > PRESS_TIMEOUT:
            if held_since is None:
                raise SkillFailure("force never reached", f"{measured:.1f} N of {force:.0f} N on {at}")
            raise SkillFailure("not attached", f"{pair[0]} did not attach to {pair[1]}")


def flange_sense(arm: Arm, data: mujoco.MjData, axis: np.ndarray) -> float:
    """+1 where turning the flange (the last joint) up its range turns the tool about `axis` (a
    thread's: the screwing sense), -1 where down."""
    return float(np.sign(arm.site_jacobian(data, arm.tcp_site)[3:, -1] @ axis))


def flange_range(arm: Arm) -> np.ndarray:
    """The flange's range less the margin a twist keeps to it (±229°, DS: facts/yumi.md)."""
    return arm.model.jnt_range[arm.joint_ids[-1]] + [LIMIT_MARGIN, -LIMIT_MARGIN]


def wound(arm: Arm, sense: float) -> np.ndarray:
    """The arm's joints where they are, the flange at the end of its range a screwing in `sense`
    starts from: the stroke after it turns the whole range (450°, 1.25 turns) before a regrasp."""
    q = arm.q_ref.copy()
    low, high = flange_range(arm)
    q[-1] = low if sense > 0 else high
    return q


class Screwing:
    """Wrist strokes that turn the piece in the fingers home on a thread (clockwise seen along it:
    a right-hand thread), set on the thread's start, coaxial, when this is made."""

    def __init__(self, assembly: Assembly, arm: Arm, data: mujoco.MjData, carrier: str) -> None:
        self.assembly, self.arm, self.data, self.carrier = assembly, arm, data, carrier
        self.thread = assembly.threads[carrier]
        # The twist's null space holds the joints where the screwing starts.
        self.posture = arm.q_ref.copy()
        # Where the thread's axis is as the screwing starts: the twist is corrected towards it, so
        # that what the integrated twist drifts (joints held at their limits leave the others short
        # of the twist) does not push the threaded pieces across their seat.
        self.anchor = data.xpos[self.thread.carrier].copy()
        # The flange turns the piece: its joint's axis is the tool's, along or against the thread's.
        self.flange_sense = flange_sense(arm, data, self.axis)
        self.flange_low, self.flange_high = flange_range(arm)

    @property
    def axis(self) -> np.ndarray:
        """The thread's axis now: the carrier's z (the piece advances along it, into the threaded one)."""
        return self.data.xmat[self.thread.carrier].reshape(3, 3)[:, 2]

    def stroke(self) -> Generator[None, None, bool]:
        """Turn the piece by one stroke of the wrist, or less where the flange would run out of its
        range; True where the thread is tight: at its end, or home and no longer advancing (the piece
        seated on its face)."""
        data, tcp, carrier = self.data, self.arm.tcp_site, self.thread.carrier
        turned = 0.0
        # Where along the axis the fingers hold the piece: they go down the thread with it.
        grasp_depth = (data.site_xpos[tcp] - data.xpos[carrier]) @ self.axis

        def screwed() -> float:
            return self.assembly.thread_progress(self.carrier, data)

        window_end = data.time + SCREW_STALL_WINDOW
        window_progress = screwed()
        # A stroke ends where the flange would run out of its range (the next starts a stroke back).
        while turned < SCREW_STROKE and self.flange_low < self.arm.q_ref[-1] + self.flange_sense * 0.01 \
                < self.flange_high:
            progress = screwed()
            if progress >= SCREW_TIGHT:
                return True
            if data.time >= window_end:
                stalled = progress - window_progress < SCREW_STALL_PROGRESS
                if stalled and self.assembly.is_home(self.carrier, data):
                    return True
                window_end, window_progress = data.time + SCREW_STALL_WINDOW, progress
            self._turn(grasp_depth)
            turned += SCREW_SPEED * control_period(self.arm.model)
            yield
        return False

    def _turn(self, grasp_depth: float) -> None:
        """One step of the screwing twist: spinning about the thread's axis, advancing by its pitch
        per turn, and pulled back onto the axis where the screwing started, the fingers at
        `grasp_depth` along it."""
        data, axis = self.data, self.axis
        spin = axis * SCREW_SPEED
        # About the thread's axis, not the TCP's: a grasp a little off-centre must not drag the
        # threaded piece round in a circle.
        lever = data.site_xpos[self.arm.tcp_site] - data.xpos[self.thread.carrier]
        drift = self.anchor - data.xpos[self.thread.carrier]
        drift += (grasp_depth - lever @ axis - drift @ axis) * axis
        advance = axis * self.thread.pitch * SCREW_SPEED / (2 * np.pi)
        twist_step(self.arm, data, self.arm.tcp_site, advance + np.cross(spin, lever) + SCREW_HOLD_GAIN * drift,
                   spin, self.posture, wrist_speed=self.flange_sense * SCREW_SPEED)

    def turned_back(self) -> np.ndarray:
        """The arm's joints where they are, the flange turned back within its range by what the
        thread still needs (a stroke at most): where the next stroke starts."""
        remaining = self.thread.turns * (1.0 - self.assembly.thread_progress(self.carrier, self.data))
        back = min(SCREW_STROKE, remaining + SCREW_TURN_BACK_MARGIN)
        q = self.arm.q_ref.copy()
        q[-1] = np.clip(q[-1] - self.flange_sense * back, self.flange_low, self.flange_high)
        return q
