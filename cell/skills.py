"""Skill primitives of the YuMi arms, and the interpreter that runs a sub-action's steps.

Every primitive is a generator: it writes the arm's commands for the coming control period (a few
physics steps, `cell.motion.control_period`) and yields, and the executor steps the physics through
it once for all the arms (and the human) that are working.
So the two arms run concurrently in one simulation. A primitive that cannot do its job raises
`SkillFailure` with one of `CAUSES`; its success is read from the simulated state, never assumed.

A primitive composes the arm's planner (`cell/planner.py`: joint moves and straight tool lines
clear of the cell, timed by ruckig) with its controllers (`cell/controllers.py`: following those
moves, the fingers and the suction cup, and the contact work of pressing and screwing, a
differential-kinematics loop on the tool's twist with the press force from MuJoCo's contact forces).
"""

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import TypeVar
from weakref import WeakKeyDictionary

import numpy as np

from cell.arm import Arm
from cell.assembly import THREAD_HOME
from cell.controllers import (FINGER_HOME, FINGER_OPEN, STROKE_TOLERANCE, VACUUM_SETTLE, Screwing, Skill, alongside,
                              close_on, fingers_to, flange_sense, follow, hold_for, hold_until, hold_until_still, open_hand,
                              press_down, stroke, wound)
from cell.failures import CAUSES, ArmInTheWay, GiveWay, SkillFailure
from cell.motion import MIN_LINE_LENGTH_M, JointTrajectory
from cell.planner import ArmPlanner, followed
from cell.reach import VACUUM_EXTENDED
from cell.poses import tool_down, tool_facing, upright_on, yaw_of
from cell.simulation import CellSim
from cell.subactions import Step

__all__ = ["ACTIVITIES", "CAUSES", "ArmSkills", "Held", "Skill", "SkillFailure", "time_split"]

# What an arm's simulated time is spent on (issue 18, item 6): moving at the arm's limits; moving
# slowed (an AccSet below 100 %, a guarded approach, the screwing wrist's strokes); dwelling (the
# fingers or the suction cup at work, a press holding its force, a piece settling in the hand);
# waiting for the other arm; and a screwing's regrasps (letting go, turning back, taking it again).
MOVING, SLOWED, DWELLING, WAITING, REGRASP = ACTIVITIES = ("moving", "slowed", "dwelling", "waiting", "regrasp")
# The split of each arm's last sub-action, by cell and agent (`time_split`).
_SPLITS: "WeakKeyDictionary[CellSim, dict[str, dict[str, float]]]" = WeakKeyDictionary()
T = TypeVar("T")

# Heights of the approach and retreat lines above a grasp, a seat or a press point (m), and of
# the lift with a piece in the hand: over the neighbouring pieces, whatever swings below the hand.
CLEARANCE = 0.06
LIFT = 0.12
# Fingertips this far above the bottom of a piece stay clear of the 6 mm pocket walls (physics.md).
DEFAULT_GRASP_HEIGHT = 0.008
# A grasp or a vacuum hold counts when the piece has followed a lift within this fraction.
LIFT_FOLLOW_FRACTION = 0.8
# A piece further than this from where a pick expects it (`from`) is missing.
MISSING_DISTANCE = 0.02
# A piece slid by the cup: within this of the distance asked, after at most this many lines.
PULL_TOLERANCE = 0.003
PULL_TRIES = 4
# A frame whose z is within 25° of world up is a top face (picked with the tool pointing down).
FACING_UP = np.cos(np.radians(25.0))
# How far an arm backs off along its tool after letting go where it is (m).
RELEASE_BACKOFF = 0.02
# How long a piece may take to settle in the hand before it is aimed with (s).
SETTLE_TIMEOUT = 0.5
# How much further out along its frame's axis a piece is held for a hand-off where the arm finds no
# clear pose at the frame itself (m): the shaker's large cap over a glass stood on its foot in the
# warehouse, 25 mm taller than a glass alone, which the left arm's elbow met.
HOLD_OUT_RISES = (0.0, 0.035, 0.07, 0.105)
SCREW_MAX_STROKES = 10
# How far past home (of the thread's travel) a piece let go after a stroke that did not tighten it
# must be to count as screwed home.
SCREW_HOME_MARGIN = 0.05
# And one seated on its face by the stroke: the shaker's small cap seats at 0.980-0.984 of the travel
# and stays there let go (perturbed calibration, cells 1-6); less is a stroke that slipped in the fingers.
SCREW_SEATED_MARGIN = 0.02
# The fingers let go of a screwed piece this far clear of it on each side (m), to turn back round it.
SCREW_RELEASE = 0.004
# A regrasp takes the piece again at its first grasp's depth where it lies further than this from
# it along the thread (m); nearer, the fingers close where they are.
REGRASP_DEPTH_TOLERANCE = 0.002
# A screwing's flange further than this from the end of its range it starts from is wound there
# first (rad): a stroke short of a whole range costs a regrasp, about 1 s.
WIND_TOLERANCE = np.radians(30.0)
# Turns about its axis tried for a piece on a place's long way down to a stop, where it may land at
# any yaw: the arm's posture there decides how quick that straight line is.
DOWN_TURNS = (0.0, 30.0, -30.0)  # degrees
# A press with the cup goes straight down where the cup is already this near over its point (m).
PRESS_OVER_M = 0.005
# A press's guarded move starts this far above where what it presses resists (m): a piece the
# robots set down lies within millimetres of its frame in height.
PRESS_GUARD = 0.005
# A move blocked by the other arm is planned again this often (s), for at most this long (s) before
# it fails: the arms' interlock, one waiting for the other to move on, as a robot controller's world
# zones make one wait (the products of a pipeline work side by side). Where each waits for the other,
# the one that waited last gives way, at most GIVE_WAY_TIMES times in a step.
INTERLOCK_RETRY = 0.1
INTERLOCK_TIMEOUT = 5.0
GIVE_WAY_TIMES = 3


@dataclass
class Held:
    """A piece in the hand, and how it is held."""

    body: int
    mode: str  # "fingers" or "vacuum"


def time_split(cell: CellSim, agent: str) -> dict[str, float]:
    """Where the simulated time of `agent`'s last sub-action in `cell` went, by `ACTIVITIES` (s):
    each control tick it ran counted once, in what it was doing; empty where it ran none."""
    return dict(_SPLITS.get(cell, {}).get(agent, {}))


class ArmSkills:
    """The primitives of one arm working on one product of the cell."""

    def __init__(self, cell: CellSim, arm: Arm, product: int, agent: str,
                 handled: tuple[int, ...] = ()) -> None:
        self.cell, self.arm, self.product, self.agent = cell, arm, product, agent
        self.model, self.data = cell.model, cell.data
        # `handled`: the pieces the sub-action moves, not obstacles to its planned moves.
        self.planner = ArmPlanner(cell, arm, handled)
        self.held = None
        # What the arm does in the coming control tick (`ACTIVITIES`); None in a planned motion,
        # counted as at the limits or slowed by the AccSet it runs at.
        self.activity: str | None = None
        self.split = dict.fromkeys(ACTIVITIES, 0.0)

    @property
    def held(self) -> Held | None:
        return self._held

    @held.setter
    def held(self, held: Held | None) -> None:
        # The cell knows what each hand holds: the other arm waits on it in a hand-off; the planner
        # moves it with the hand.
        self._held = held
        self.cell.holding[self.arm.side] = self.planner.in_hand = None if held is None else held.body

    # ---- time split ----------------------------------------------------------------------------

    def _doing(self, activity: str, skill: Generator[None, None, T]) -> Generator[None, None, T]:
        """Run `skill` with its ticks counted as `activity` (inner ones, a press's hold in its
        guarded move, count as their own)."""
        outer, self.activity = self.activity, activity
        try:
            return (yield from skill)
        finally:
            self.activity = outer

    def _dwell(self, skill: Generator[None, None, T]) -> Generator[None, None, T]:
        return (yield from self._doing(DWELLING, skill))

    def _on_the_way(self, motion: Skill, hand: Skill) -> Skill:
        """A hand's controller run alongside a motion (`alongside`): its ticks are the motion's while
        the motion runs, dwelling once only the hand is still at work."""
        def motion_then_dwell() -> Skill:
            yield from motion
            self.activity = DWELLING

        outer = self.activity
        try:
            yield from alongside(self.arm, self.data, motion_then_dwell(), hand)
        finally:
            self.activity = outer

    def _counted(self, skill: Skill) -> Skill:
        """Yield what `skill` yields, counting the simulated time until it runs again (a tick, or a
        stretch planned ahead, `Ahead`, as far as it went) in the activity it was spent in."""
        for commands in skill:
            activity = self.activity or (MOVING if self.planner.fraction >= 1.0 else SLOWED)
            started = self.data.time
            yield commands
            self.split[activity] += self.data.time - started

    # ---- motion ------------------------------------------------------------------------------

    def acc_set(self, fraction: float, loaded: bool = False) -> Skill:
        """Lower the arm's accelerations and jerks to `fraction` of its limits for the rest of the
        sub-action (as RAPID's AccSet does): a tall, top-held shaker must not swing. With `loaded`,
        only the moves with a piece in the hand: the empty hand goes at the arm's limits."""
        if not 0.0 < fraction <= 1.0:
            raise SkillFailure("ik", f"acc_set fraction {fraction} is not in (0, 1]")
        self.planner.acceleration_fraction, self.planner.loaded_only = fraction, loaded
        yield

    def _planned(self, plan: Callable[[], T]) -> Generator[None, None, T]:
        """`plan()`, made again every INTERLOCK_RETRY s while the arm holds still where the other
        arm stands in every way (`ArmInTheWay`), up to INTERLOCK_TIMEOUT."""
        waited = 0.0
        other = self.cell.other_arm(self.arm)
        try:
            while True:
                try:
                    return plan()
                except ArmInTheWay as blocked:
                    if waited >= INTERLOCK_TIMEOUT - 1e-9:
                        raise
                    if self.arm.waiting_since is None:
                        self.arm.waiting_since = self.data.time
                    if other.waiting_since is not None and self.arm.may_give_way and (
                            not other.may_give_way
                            or (other.waiting_since, other.side) < (self.arm.waiting_since, self.arm.side)):
                        raise GiveWay(blocked.detail) from None
                yield from self._doing(WAITING, hold_for(self.arm, self.data, INTERLOCK_RETRY))
                waited += INTERLOCK_RETRY
        finally:
            self.arm.waiting_since = None

    def move_to(self, position: np.ndarray, rotation: np.ndarray, site: int | None = None,
                away: np.ndarray | None = None, avoiding: int | None = None) -> Skill:
        """Move the tool (the TCP, or `site`) to a pose by a route clear of the cell (`ArmPlanner.move`)."""
        move = yield from self._planned(lambda: self.planner.move(position, rotation, site, away, avoiding))
        yield from self._follow(move.trajectories)
        if move.down_to is not None:
            yield from self.line_to(move.down_to, site=site)

    def move_joints(self, goal: np.ndarray) -> Skill:
        """Point-to-point joint move by a route clear of the cell (`ArmPlanner.move_joints`)."""
        yield from self._follow((yield from self._planned(lambda: self.planner.move_joints(goal))))

    def line_to(self, position: np.ndarray, site: int | None = None, rotation: np.ndarray | None = None) -> Skill:
        """Straight line of a tool site to `position`, orientation kept (approach and retreat) or
        turned on the way to `rotation`."""
        yield from self._follow([(yield from self._planned(lambda: self.planner.line(position, site, rotation)))])

    def _follow(self, trajectories: list[JointTrajectory]) -> Skill:
        """Follow trajectories in turn, having said so for the other arm's planner (`Arm.reserve`)."""
        if trajectories:
            self.arm.reserve(self.data.time, followed(trajectories))
        for trajectory in trajectories:
            yield from follow(self.arm, self.data, trajectory)

    def move_over(self, at: str, height: float, piece: str, tool: str = "fingers") -> Skill:
        """Move the tool (`tool`: the fingers' TCP or the suction cup), pointing down and turned as a
        pick of `piece` takes it, `height` over frame `at`: an arm waiting there for the other's
        hand-off has only a short move left to take the piece."""
        site = self._tool_site(tool)
        position, _ = self.cell.frame(at, self.product, self.agent)
        yield from self.move_to(position + [0.0, 0.0, height], tool_down(self.cell.pick_yaw(self.arm.side, piece)),
                                site=site)

    # ---- sensing -------------------------------------------------------------------------------

    def piece(self, name: str) -> int:
        return self.cell.piece_body(name, self.product, self.agent)

    def piece_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def _require_held(self, body: int) -> None:
        if self.held is None or self.held.body != body:
            raise SkillFailure("dropped", f"{self.model.body(body).name} is not in the hand")

    def _tool_site(self, tool: str) -> int:
        """The site of a tool by its name in a skills file: the fingers' TCP or the suction cup's face."""
        return self.arm.tcp_site if tool == "fingers" else self.arm.vacuum_site

    def _held_site(self) -> int:
        """The tool site holding the piece in the hand: the fingertips or the suction cup's face."""
        return self.arm.tcp_site if self.held.mode == "fingers" else self.arm.vacuum_site

    def _check_present(self, body: int, expected: str | None) -> None:
        """A piece that should be at a frame (its warehouse cell) and is not there is missing."""
        if expected is None:
            return
        position, _ = self.cell.frame(expected, self.product, self.agent)
        distance = float(np.linalg.norm(self.data.xpos[body] - position))
        if distance > MISSING_DISTANCE:
            raise SkillFailure("missing piece", f"{self.model.body(body).name} is not at {expected} "
                                                f"(it is {distance * 1e3:.0f} mm away)")

    # ---- grasping ------------------------------------------------------------------------------

    def _close_on(self, body: int) -> Skill:
        fingers = set(self.arm.finger_geoms)
        yield from self._dwell(close_on(self.arm, self.data, lambda: self.cell.touching(fingers, body),
                                        self.model.body(body).name))

    def _settle_in_hand(self, body: int) -> Skill:
        yield from self._dwell(hold_until_still(self.arm, self.data, lambda: self.cell.at_rest(body), SETTLE_TIMEOUT))

    def _lift_and_check(self, body: int, site: int, height: float = LIFT) -> Skill:
        before = self.data.xpos[body, 2]
        position, _ = self.arm.site_pose(self.data, site)
        yield from self.line_to(position + [0.0, 0.0, height], site=site)
        if self.data.xpos[body, 2] - before < LIFT_FOLLOW_FRACTION * height:
            raise SkillFailure("grasp missed", f"{self.model.body(body).name} did not follow the lift")

    def finger_pick(self, piece: str, grasp_height: float = DEFAULT_GRASP_HEIGHT,
                    yaw: float | None = None, offset: float = 0.0, lift: float = LIFT,
                    relative_to: str | None = None, opening: float = FINGER_OPEN, **where: str) -> Skill:
        """Fingers straddle the piece's axis (or, `offset` from it along the fingers' opening, a
        wall: the rim of a glass), tips `grasp_height` above its bottom, their opening at `yaw`
        degrees from world x (from the x axis of piece `relative_to`: a grasp that holds a product
        the same way whatever way it stands), each `opening` open (a little wider than the piece: the
        fingers close at 25 mm/s); close; lift it `lift` (over whatever stands around it). With
        `from`, the piece must be at that frame."""
        body = self.piece(piece)
        self._check_present(body, where.get("from"))
        position, rotation = self.piece_pose(body)
        yaw_rad = np.radians(yaw) if yaw is not None else self.cell.pick_yaw(self.arm.side, piece)
        if relative_to is not None:
            yaw_rad += yaw_of(self.piece_pose(self.piece(relative_to))[1])
        tool = tool_down(yaw_rad)
        grasp = position + rotation[:, 2] * grasp_height + tool[:, 0] * offset
        # Opened on the way over the piece.
        yield from self._on_the_way(self.move_to(grasp + [0.0, 0.0, CLEARANCE], tool, avoiding=body),
                                    fingers_to(self.arm, self.data, opening))
        yield from self.line_to(grasp)
        yield from self._close_on(body)
        self.held = Held(body, "fingers")
        yield from self._lift_and_check(body, self.arm.tcp_site, lift)

    def vacuum_pick(self, piece: str, at: str | None = None, offset: tuple[float, float] = (0.0, 0.0),
                    pull: float = 0.0, lift: bool = True, **where: str) -> Skill:
        """The pad on a face of the piece (the frame `at`, or its top), at `offset` from the
        frame's origin in the piece's plane; vacuum on; lift. With `pull`, the piece is first slid
        that far along the face's normal on what it stands on (out from under a press);
        without `lift` it stays there, held. With `from`, the piece must be at that frame."""
        body = self.piece(piece)
        self._check_present(body, where.get("from"))
        height = 0.0 if at else self.cell.piece_height(piece)
        face, normal = self._vacuum_face(body, at, offset, height)
        site = self.arm.vacuum_site
        yield from self._dwell(stroke(self.arm, self.data, extended=True))
        if normal[2] > FACING_UP:
            tools = [tool_down(self.cell.pick_yaw(self.arm.side, piece))]
        else:  # a side face: approached along its normal, the fingers up or down, whichever reaches
            tools = [tool_facing(normal, roll_up=True), tool_facing(normal, roll_up=False)]
        # The hand beside the cup may be on either side of it: a clear approach pose first.
        reachable = self.planner.reachable(face + normal * CLEARANCE, tools, site)
        if not reachable:
            raise SkillFailure("ik", f"{self.arm.side} arm: no IK solution for the pad facing "
                                     f"{self.model.body(body).name} at {np.round(face, 4).tolist()}")
        yield from self.move_to(face + normal * CLEARANCE, reachable[0], site=site, away=normal, avoiding=body)
        # Onto the face with the vacuum on: the cup seals within its reach (the pad's contact margin)
        # and draws on a piece that its touch would push away (a glass sliding on a press's bed).
        self.data.ctrl[self.arm.vacuum_actuator] = 1.0
        yield from self.line_to(face, site=site)
        yield from self._dwell(hold_for(self.arm, self.data, VACUUM_SETTLE))
        self.held = Held(body, "vacuum")
        if pull:
            yield from self._pull(body, normal, pull, lambda: self._vacuum_face(body, at, offset, height))
        if lift:
            yield from self._lift_and_check(body, site)

    def _vacuum_face(self, body: int, at: str | None, offset: tuple[float, float],
                     height: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the pad goes on the piece now (the frame `at`, or its top, `height` up) and the
        face's outward normal."""
        position, rotation = self.cell.frame(at, self.product, self.agent) if at else self.piece_pose(body)
        return position + rotation @ np.array([*offset, height]), rotation[:, 2]

    def _pull(self, body: int, normal: np.ndarray, pull: float,
              face: Callable[[], tuple[np.ndarray, np.ndarray]]) -> Skill:
        """Slide the piece on the cup `pull` along `normal`. The compliant cup stretches as it drags
        the piece: the line is extended by what the piece lagged, until the piece itself has come
        the whole way. Where the cup has come off the piece (a tall glass on a foot rocked off it as
        the line stopped, 5 mm short in calibration cell 1), it goes back onto the face, sealed
        again, first."""
        start = self.data.xpos[body].copy()
        site = self.arm.vacuum_site
        for _ in range(PULL_TRIES):
            lagged = pull - float((self.data.xpos[body] - start) @ normal)
            if lagged < PULL_TOLERANCE:
                return
            if not self.cell.touching({self.arm.vacuum_pad_geom}, body):
                yield from self.line_to(face()[0], site=site)
                yield from self._dwell(hold_for(self.arm, self.data, VACUUM_SETTLE))
            position, _ = self.arm.site_pose(self.data, site)
            yield from self.line_to(position + normal * lagged, site=site)
        raise SkillFailure("dropped", f"{self.model.body(body).name} slid {(pull - lagged) * 1e3:.0f} mm "
                                      f"of {pull * 1e3:.0f} mm")

    def release(self, retreat: list[float] | None = None) -> Skill:
        """Let go of the held piece where it is; back off along the tool's axis (as far as that
        keeps clear of the cell, `ArmPlanner.back_off`), and by `retreat`
        (m, world frame: out of the other arm's way in a hand-off) before the piece counts as free."""
        if self.held is None:
            raise SkillFailure("dropped", "nothing in the hand to release")
        site = self._held_site()
        yield from self._dwell(open_hand(self.arm, self.data, self.held.mode))
        if self.held.mode == "vacuum":
            # The cup draws back from the piece before the arm moves (a hand turned over, under the
            # piece, must not drop its elbow onto what is below).
            yield from self._dwell(stroke(self.arm, self.data, extended=False))
        # From where the site is now: the drawn-back cup's face is 50 mm behind where it held.
        position, rotation = self.arm.site_pose(self.data, site)
        line, backed_off = yield from self._planned(
            lambda: self.planner.back_off(position, -rotation[:, 2], RELEASE_BACKOFF, site))
        yield from self._follow([line] if line is not None else [])
        if retreat is not None:
            yield from self.line_to(backed_off + np.asarray(retreat, dtype=float), site=site)
        # Only now, backed off, is the piece free for the other arm (a hand-off waits on it).
        self.held = None
        self.cell.presented[self.arm.side] = None

    def place(self, piece: str, at: str, yaw: float | None = None, release_height: float = 0.002,
              by: str | None = None, height: float = 0.0, flipped: bool = False,
              approach: float = LIFT, settle_above: float = 0.0, frame_yaw: float | None = None,
              retreat: float = CLEARANCE) -> Skill:
        """Carry the held piece over a frame and let go `release_height` above it.

        The piece `by` (the held one by default; another of the held, attached group otherwise) ends
        with its origin `height` over the frame, upright along the frame's z and turned to `yaw`
        (degrees from world x), or `frame_yaw` (degrees from the frame's x: a frame per product that
        says which way its piece must face), or as it is held. The arm comes `approach` above the
        release, waits for the piece to settle in the hand (a suction cup is compliant) and aims the
        last, straight line down from there; with `settle_above`, it stops that high above the
        release, waits and aims again (a piece held off its axis swings on the long way down). It
        backs up `retreat` after letting go; less than CLEARANCE, the suction cup stays out (a press
        with it follows, from there).
        """
        body = self.piece(piece)
        self._require_held(body)
        if frame_yaw is not None:
            yaw = np.degrees(yaw_of(self.cell.frame(at, self.product, self.agent)[1])) + frame_yaw
        placed = self.piece(by) if by else body
        site = self._held_site()
        release, release_r = self._release_pose(placed, site, at, yaw, height + release_height, flipped)
        if settle_above and yaw is None:
            # A long way down to a stop, the piece's yaw free: turned about its own axis where that
            # line is quicker; the aims below keep the yaw it has then.
            held_yaw = np.degrees(yaw_of(self.piece_pose(placed)[1]))
            poses = [self._release_pose(placed, site, at, held_yaw + turn, height + release_height, flipped)
                     for turn in DOWN_TURNS]
            quickest = self.planner.quickest_down([(p + [0.0, 0.0, approach], r) for p, r in poses],
                                                  approach - settle_above, site)
            release, release_r = poses[quickest]
        yield from self.move_to(release + [0.0, 0.0, approach], release_r, site=site)
        for above in ([settle_above] if settle_above else []) + [0.0]:
            yield from self._settle_in_hand(placed)
            # Aimed in tilt too (its yaw as the move turned it): a piece that settled tilted in the
            # hand, held far from its base (a glass on its foot by the rim), would land millimetres off.
            release, release_r = self._release_pose(placed, site, at, None, height + release_height, flipped)
            yield from self.line_to(release + [0.0, 0.0, above], site=site, rotation=release_r)
        yield from self._dwell(open_hand(self.arm, self.data, self.held.mode))
        self.held = None
        back_up = self.line_to(release + [0.0, 0.0, retreat], site=site)
        if site == self.arm.vacuum_site and retreat >= CLEARANCE:  # drawn in on the way up
            yield from self._on_the_way(back_up, stroke(self.arm, self.data, extended=False))
        else:
            yield from back_up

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

    # ---- contact work --------------------------------------------------------------------------

    def press(self, at: str, force: float, attaches: list[str], tool: str = "fingers",
              offset: tuple[float, float] = (0.0, 0.0), travel: float = 0.0) -> Skill:
        """Press down on a frame until the contact force holds at `force` and the pair attaches.
        With `travel`, what is pressed gives that far before it resists (a sprung lever): the arm
        pushes it down at its own speed to PRESS_GUARD short of that, and is guarded only from there."""
        site = self._tool_site(tool)
        frame_p, _ = self.cell.frame(at, self.product, self.agent)
        point = frame_p + [*offset, 0.0]
        current_p, current_r = self.arm.site_pose(self.data, site)
        approach = self.move_to(point + [0.0, 0.0, CLEARANCE], tool_down(yaw_of(current_r)), site=site)
        over = current_p - point
        if tool == "vacuum" and self._cup_out() and np.hypot(*over[:2]) < PRESS_OVER_M and \
                0.0 < over[2] <= CLEARANCE and current_r[2, 2] < -FACING_UP:
            # Already over the point, the cup out and pointing down (a place just let go there):
            # straight down from here.
            pass
        elif tool == "fingers":  # closed on the way (the TCP is between the fingertips either way)
            yield from self._on_the_way(approach, fingers_to(self.arm, self.data, 0.0))
        else:  # the cup's face is the site: out before the move is planned to it
            yield from self._dwell(stroke(self.arm, self.data, extended=True))
            yield from approach
        yield from self.line_to(point + [0.0, 0.0, PRESS_GUARD - travel], site=site)
        child, parent = (self.piece(name) for name in attaches)

        def holding() -> None:
            self.activity = DWELLING

        yield from self._doing(SLOWED, press_down(
            self.arm, self.data, site, force, lambda: self.cell.contact_force(self.arm.bodies, None),
            lambda: self.cell.assembly.is_attached(child, parent), at, attaches, on_contact=holding))
        position, _ = self.arm.site_pose(self.data, site)
        back_up = self.line_to(position + [0.0, 0.0, CLEARANCE], site=site)
        if tool == "fingers":
            yield from self._on_the_way(back_up, fingers_to(self.arm, self.data, FINGER_HOME))
        else:  # drawn in on the way up, clear of what it pressed
            yield from self._on_the_way(back_up, stroke(self.arm, self.data, extended=False))

    def _cup_out(self) -> bool:
        return abs(float(self.data.qpos[self.arm.stroke_qpos_adr]) - VACUUM_EXTENDED) <= STROKE_TOLERANCE

    def screw(self, piece: str, thread: str) -> Skill:
        """Set the held piece on the thread's start, coaxial, and turn it home by wrist strokes
        (clockwise seen along the thread: a right-hand thread), following the pitch down and
        regrasping after each stroke, until the thread reaches its end."""
        body = self.piece(piece)
        carrier = self.cell.thread_name(thread, self.product)
        self._require_held(body)
        yield from self._onto_thread_start(body, carrier)
        screwing = Screwing(self.cell.assembly, self.arm, self.data, carrier)
        # Where along the thread's axis the fingers hold the piece (from its origin): each regrasp
        # takes it there again.
        depth = float((self.data.site_xpos[self.arm.tcp_site] - self.data.xpos[body]) @ screwing.axis)
        for _ in range(SCREW_MAX_STROKES):
            seated = yield from self._doing(SLOWED, screwing.stroke())
            if not self.cell.assembly.is_engaged(carrier, self.data):
                raise SkillFailure("thread not engaged", f"{self.model.body(body).name} did not catch on {thread}")
            if seated:
                # The arm stops pushing (its reference where it is) before the fingers let go: the
                # piece is left on its seat, not pressed into it.
                self.arm.command(self.data, self.arm.q(self.data))
            # Opened SCREW_RELEASE clear of it: the fingers turn back round the piece without dragging it.
            yield from self._dwell(fingers_to(self.arm, self.data, min(
                float(self.data.qpos[self.arm.finger_qpos_adr]) + SCREW_RELEASE, FINGER_OPEN)))
            self.held = None
            # Home is checked once it is free, and another stroke turns it on if not. A stroke that
            # ran out of the flange's range (1.24 of the thread's 1.5 turns) leaves it only just home
            # (0.89-0.92 of the travel): it must be home by a margin to count without the stroke that
            # tightens it.
            progress = self.cell.assembly.thread_progress(carrier, self.data)
            if progress >= THREAD_HOME + (SCREW_SEATED_MARGIN if seated else SCREW_HOME_MARGIN):
                break
            yield from self._doing(REGRASP, self._regrasp(body, screwing, depth))
        else:
            raise SkillFailure("timeout", f"{thread} not at its end after {SCREW_MAX_STROKES} strokes")
        position, _ = self.arm.site_pose(self.data, self.arm.tcp_site)
        yield from self.line_to(position + [0.0, 0.0, CLEARANCE])

    def _onto_thread_start(self, body: int, carrier: str) -> Skill:
        """Bring the held piece over the thread's start, the elbow where the screwing has room, then
        down onto it, aimed again once the piece has settled in the fingers (as a place is)."""
        goal, goal_r = self._thread_start_tool_pose(body, carrier)
        yield from self.move_to(goal + [0.0, 0.0, CLEARANCE], goal_r)
        yield from self._follow(self.planner.roomier_elbow())
        # The flange wound to the end of its range the screwing starts from, where the move left it
        # elsewhere: the piece turns with it about its own axis (the TCP is on the flange's axis).
        axis = self.data.xmat[self.cell.assembly.threads[carrier].carrier].reshape(3, 3)[:, 2]
        start = wound(self.arm, flange_sense(self.arm, self.data, axis))
        if abs(start[-1] - self.arm.q_ref[-1]) > WIND_TOLERANCE:
            try:
                yield from self._follow(self.planner.first_clear([[start]]))
            except SkillFailure as failure:  # not clear: the strokes start where the flange is
                if failure.cause != "collision":
                    raise
        yield from self._settle_in_hand(body)
        goal, _ = self._thread_start_tool_pose(body, carrier)
        yield from self.line_to(goal)

    def _regrasp(self, body: int, screwing: Screwing, depth: float) -> Skill:
        """The wrist alone turns back over the released piece (the TCP is on its axis: the open
        fingers turn about the piece without pushing it) and takes it again, `depth` along the axis
        from its origin where it has slipped that far from the fingertips."""
        yield from self._follow((yield from self._planned(lambda: self.planner.first_clear([[screwing.turned_back()]]))))
        # Over the piece's axis again (the thread has centred it on its own), then take it.
        tcp = self.data.site_xpos[self.arm.tcp_site].copy()
        offset = tcp - self.data.xpos[body]
        along = offset @ screwing.axis
        correction = along * screwing.axis - offset
        # A piece that dropped down its thread as the fingers let go (the arm had held it back) would
        # be missed by fingers closing where they are.
        if abs(along - depth) > REGRASP_DEPTH_TOLERANCE:
            correction += (depth - along) * screwing.axis
        if np.linalg.norm(correction) >= MIN_LINE_LENGTH_M:  # less, the closing fingers centre it
            yield from self.line_to(tcp + correction)
        yield from self._close_on(body)
        self.held = Held(body, "fingers")

    def _thread_start_tool_pose(self, body: int, carrier: str) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose that sets the held piece on the thread's start, from how it sits in the hand."""
        return self._tool_for(body, self.arm.tcp_site, *self.cell.assembly.thread_start_pose(carrier, self.data))

    # ---- hand-offs -----------------------------------------------------------------------------

    def present(self, piece: str, at: str, flipped: bool = False) -> Skill:
        """Hold the piece out at a frame (its origin there, upright or turned over): a hand-off."""
        body = self.piece(piece)
        self._require_held(body)
        site = self._held_site()
        position, rotation = self._release_pose(body, site, at, None, 0.0, flipped)
        frame_z = self.cell.frame(at, self.product, self.agent)[1][:, 2]
        # Where no pose at the frame keeps the arm clear (a tall piece standing below its elbow),
        # a little further out along the frame's axis.
        for rise in HOLD_OUT_RISES:
            held_out = self.planner.hold_out(position + rise * frame_z, rotation, frame_z, site)
            if held_out is not None:
                break
        else:
            raise SkillFailure("ik", f"{self.arm.side} arm cannot hold {self.model.body(body).name} out at {at}")
        yield from self.move_to(position + rise * frame_z, held_out, site=site)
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

        yield from self._doing(WAITING, hold_until(self.arm, self.data, done, timeout,
                                                   f"{attached or held_by or released_by or idle or presented_by}"))

    def home(self) -> Skill:
        """Back to `home`, fingers at their home opening, vacuum off, at rest."""
        self.data.ctrl[self.arm.vacuum_actuator] = 0.0
        yield from self._on_the_way(self.move_joints(self.cell.home_q(self.arm.side)),
                                    fingers_to(self.arm, self.data, FINGER_HOME))

    def _giving_way(self, step: Step) -> Skill:
        """Run one step; where it must give way to the other arm (`GiveWay`) before it has taken or let
        go of anything, home and the step again."""
        for attempt in range(GIVE_WAY_TIMES + 1):
            held = self.held
            self.arm.may_give_way = attempt < GIVE_WAY_TIMES
            try:
                yield from getattr(self, step.primitive)(**step.args)
                return
            except GiveWay:
                if self.held is not held:
                    raise
            finally:
                self.arm.may_give_way = False
            yield from self.move_joints(self.cell.home_q(self.arm.side))

    def run(self, steps: tuple[Step, ...]) -> Skill:
        """Interpret a sub-action's steps, then return home (every sub-action ends at home)."""
        self.cell.busy[self.agent] = True
        self.split = _SPLITS.setdefault(self.cell, {})[self.agent] = dict.fromkeys(ACTIVITIES, 0.0)
        try:
            for step in steps:
                yield from self._counted(self._giving_way(step))
            yield from self._counted(self.home())
        finally:
            self.cell.busy[self.agent] = False
            self.arm.at_rest()  # stopped where it is, on every path
