"""Motion planning for one arm of the cell: which joint moves and straight tool lines take it to a
goal clear of the cell, the other arm and the pieces, timed by ruckig (`cell/motion.py`).

A plan is made from the simulated state of the instant it is asked for (the arm at its commanded
reference) and is returned as trajectories; following them is the controllers' (cell/controllers.py).
A goal that cannot be reached raises `SkillFailure` ("ik"), one that every route would hit raises
it with "collision".
"""

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import cache

import numpy as np

from cell.arm import RESERVED_PERIOD, Arm
from cell.failures import ArmInTheWay, SkillFailure
from cell.motion import JointLimits, JointTrajectory, MotionError, plan_joint_move, plan_tcp_line
from cell.poses import tool_down, yaw_of
from cell.simulation import PLANNING_CLEARANCE, CellSim, Hit

# A move that would hit something goes by way of the pose this much above its goal.
VIA_HEIGHT = 0.15
# Room an arm holding a piece out for the other keeps to the cell (m).
HOLD_OUT_CLEARANCE = 0.025
# Room a screwing arm's joints (the flange's excepted) keep to their limits where the elbow allows.
JOINT_ROOM = np.radians(20.0)
# A place's other poses over its stop are taken where their line down is this much quicker (s).
DOWN_SAVING_S = 0.3
# The parts of a back-off tried, longest first, where the whole would not keep clear (`back_off`).
BACK_OFF_FRACTIONS = (1.0, 0.5, 0.25)
# Turns about the tool's axis whose IK solutions seed a pose that IK does not find from the arm's
# seeds (rad), nearest first.
SEED_TURNS = np.radians([10.0, -10.0, 20.0, -20.0])


def sample_times(trajectory: JointTrajectory) -> np.ndarray:
    """Times along a trajectory every RESERVED_PERIOD s, and its end: where a move is checked."""
    return np.append(np.arange(0.0, trajectory.duration, RESERVED_PERIOD), trajectory.duration)


def followed(trajectories: list[JointTrajectory]) -> np.ndarray:
    """The joint positions of (at least one) trajectories followed in turn, every RESERVED_PERIOD s
    and at the end (`Arm.reserve`)."""
    times = np.arange(0.0, sum(t.duration for t in trajectories), RESERVED_PERIOD)
    ends = np.cumsum([t.duration for t in trajectories])
    rows = []
    for time in times:
        k = min(int(np.searchsorted(ends, time, side="right")), len(trajectories) - 1)
        rows.append(trajectories[k].sample(time - (ends[k - 1] if k else 0.0))[0])
    return np.array([*rows, trajectories[-1].sample(trajectories[-1].duration)[0]])


def samples(trajectory: JointTrajectory) -> list[np.ndarray]:
    """Joint positions along a trajectory at its `sample_times`, for a collision check."""
    return [trajectory.sample(t)[0] for t in sample_times(trajectory)]


def _about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` about the unit vector `axis` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@dataclass
class Move:
    """A planned move to a tool pose: the trajectories to follow in turn, then, where every joint
    move hit and the move goes over the goal by a straight line, a last line down to `down_to`
    (planned once there)."""

    trajectories: list[JointTrajectory]
    down_to: np.ndarray | None = None


class ArmPlanner:
    """Plans the moves of one arm working on a sub-action whose pieces are `handled`."""

    def __init__(self, cell: CellSim, arm: Arm, handled: tuple[int, ...] = ()) -> None:
        self.cell, self.arm, self.data = cell, arm, cell.data
        # The pieces the sub-action moves: not obstacles to its planned moves (a tethered piece dangles).
        self.handled = handled
        # Acceleration and jerk as a fraction of the arm's limits (RAPID's AccSet); with `loaded_only`,
        # only while a piece is in the hand (the load is what needs it).
        self.acceleration_fraction = 1.0
        self.loaded_only = False
        # The piece in the hand: it moves with the hand, and must not hit anything either.
        self.in_hand: int | None = None
        # The piece a move goes to pick: an obstacle on the way there, though the sub-action moves it.
        self._avoiding: frozenset[int] = frozenset()

    @property
    def fraction(self) -> float:
        """The fraction of the arm's accelerations and jerks that a move planned now runs at."""
        return 1.0 if self.loaded_only and self.in_hand is None else self.acceleration_fraction

    @property
    def limits(self) -> JointLimits:
        limits = self.cell.limits[self.arm.side]
        f = self.fraction
        return JointLimits(limits.velocity, limits.acceleration * f, limits.jerk * f)

    # ---- moves -----------------------------------------------------------------------------------

    def move(self, position: np.ndarray, rotation: np.ndarray, site: int | None = None,
             away: np.ndarray | None = None, avoiding: int | None = None) -> Move:
        """A point-to-point joint move to a tool pose (the TCP's, or `site`'s).

        Where the direct move would hit the cell or the other arm, the move goes by way of a pose
        VIA_HEIGHT away from the goal (above it, or along `away`: coming onto the goal from there),
        of `home` (the arm's known clear pose), or both, from where the arm is or from straight above
        it. Where every one hits, a straight line over to the goal at the higher of the two heights,
        then down onto it. With `avoiding`, that piece (and what is attached to it) is an obstacle on
        the way: the one the move goes to pick.
        """
        self._avoiding = frozenset(self.cell.assembly.group(avoiding)) if avoiding is not None else frozenset()
        try:
            return self._move(position, rotation, site, away)
        finally:
            self._avoiding = frozenset()

    def _move(self, position: np.ndarray, rotation: np.ndarray, site: int | None,
              away: np.ndarray | None) -> Move:
        here = self.arm.site_pose(self.data, site if site is not None else self.arm.tcp_site)
        try:
            return Move(self.first_clear(self._routes(here, position, rotation, self._site_name(site), away)))
        except SkillFailure as failure:
            if failure.cause != "collision":
                raise
            # Every joint move would hit: a straight line over to the goal (MoveL), then down.
            high = np.array([position[0], position[1], max(here[0][2], position[2])])
            try:
                over = self.line(high, site, rotation)
            except SkillFailure:
                raise failure from None
            if self.hit(samples(over), times=sample_times(over)) is not None:
                raise failure from None
            return Move([over], position if high[2] - position[2] > 1e-3 else None)

    def _routes(self, here: tuple[np.ndarray, np.ndarray], position: np.ndarray, rotation: np.ndarray,
                name: str | None, away: np.ndarray | None) -> Iterator[list[np.ndarray]]:
        """The routes from tool pose `here` to a tool pose, generated as they are tried: a via is
        solved only once the routes before it hit."""
        here_p, here_r = here

        @cache
        def up() -> list[np.ndarray]:
            # Up from where the arm is first: away from what it has just worked on.
            q = self.solve_or_none(here_p + [0.0, 0.0, VIA_HEIGHT], here_r, name)
            return [] if q is None else [q]

        @cache
        def vias() -> list[np.ndarray]:
            # Half way, high over both ends: a joint move between far apart poses may sag between
            # them; then over the goal (and `away` from it).
            middle_p = (here_p + position) / 2
            middle_p[2] = max(here_p[2], position[2]) + VIA_HEIGHT
            points = [middle_p] + [position + VIA_HEIGHT * d for d in [np.array([0.0, 0.0, 1.0])]
                                   + ([away] if away is not None else [])]
            return [q for q in (self.solve_or_none(p, rotation, name) for p in points) if q is not None]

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

    def move_joints(self, goal: np.ndarray) -> list[JointTrajectory]:
        """A point-to-point joint move, directly or, where that would hit, first straight up from
        here, or by way of `home`."""
        here_p, here_r = self.arm.site_pose(self.data, self.arm.tcp_site)

        def routes() -> Iterator[list[np.ndarray]]:
            yield [goal]
            # Straight up; a hand turned over (after a hand-off) first turns back down where it is.
            for rotation in (here_r, tool_down(yaw_of(here_r))):
                via = self.solve_or_none(here_p + [0.0, 0.0, VIA_HEIGHT], rotation, None)
                if via is not None:
                    yield [via, goal]
            yield [self.cell.home_q(self.arm.side), goal]
            # Straight up by a line (a joint move there may swing the elbow or the hand about).
            try:
                up = self.line(here_p + [0.0, 0.0, VIA_HEIGHT])
            except SkillFailure:
                return
            yield [up.sample(up.duration)[0], goal]

        return self.first_clear(routes())

    def first_clear(self, routes: Iterable[list[np.ndarray]]) -> list[JointTrajectory]:
        """The moves of the first route (joint positions to pass through, rest to rest, from the
        arm's reference) that are all clear of the cell and the other arm; where none is and one hit
        what moves on (`_moves_on`), `ArmInTheWay`."""
        limits, hit, moving_on = self.limits, None, False
        for route in routes:
            try:
                plan = [plan_joint_move(a, b, limits) for a, b in zip([self.arm.q_ref, *route[:-1]], route)]
            except MotionError as error:
                raise SkillFailure("ik", str(error)) from None
            starts = np.cumsum([0.0] + [t.duration for t in plan[:-1]])
            hit = next(filter(None, (self.hit(samples(t), times=start + sample_times(t))
                                     for t, start in zip(plan, starts))), None)
            if hit is None:
                return plan
            moving_on |= self._moves_on(hit)
        detail = f"no clear move to the goal ({hit})"
        raise ArmInTheWay(detail) if moving_on else SkillFailure("collision", detail)

    def _moves_on(self, hit: Hit) -> bool:
        """Whether a hit is with what moves on: the other arm, a piece in a human's hands."""
        return any(body in self._other_arm.bodies for body in hit.bodies) or bool(
            set(hit.bodies) & self.cell.in_human_hands())

    def back_off(self, position: np.ndarray, direction: np.ndarray, length: float,
                 site: int | None = None) -> tuple[JointTrajectory | None, np.ndarray]:
        """A straight line (`line`) of tool `site` from `position` along `direction`, as long of
        `length` (tried whole, then by halves down to a quarter) as keeps its clearance to the cell,
        the hand empty and the sub-action's pieces no obstacle, and where it ends; no line (and
        `position`) where not even a quarter does. A release backs off so: after a suction cup's
        pull it would go on towards whatever the pull came near (the neighbouring glass, 1 mm from
        the cup, in a learning run in the cell). A line that starts within the clearance (a hand-off,
        the other hand beside this one) is what takes the hand away: it is taken whole."""
        if self.hit([self.arm.q_ref], empty_handed=True) is not None:
            end = position + direction * length
            return self.line(end, site), end
        for fraction in BACK_OFF_FRACTIONS:
            end = position + direction * length * fraction
            line = self.line(end, site)
            if self.hit(samples(line), empty_handed=True) is None:
                return line, end
        return None, position

    def line(self, position: np.ndarray, site: int | None = None,
             rotation: np.ndarray | None = None) -> JointTrajectory:
        """A straight line of a tool site (the TCP by default) to `position` from the arm's
        reference, orientation kept or turned on the way to `rotation`; `ArmInTheWay` where it would
        touch the other arm (a line goes onto pieces: only the arms are checked, for contact)."""
        try:
            line = plan_tcp_line(self.cell.ik, self._reference_qpos(), self.arm.side, position, rotation,
                                 site=self._site_name(site), limits=self.limits)
        except MotionError as error:
            raise SkillFailure("ik", str(error)) from None
        times = sample_times(line)
        hit = self.cell.path_collision(self.arm.side, samples(line), clearance=0.0,
                                       other_q=self._other_arm_at(times), obstacles=self._other_arm.bodies)
        if hit is not None:
            raise ArmInTheWay(f"no clear line to the goal ({hit})")
        return line

    # ---- poses -----------------------------------------------------------------------------------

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

        home_seed = self._home_seed()
        first = solve(self.data.qpos.copy())
        first_clear = first is not None and self.hit([first]) is None
        if first_clear:
            yield first
        second = solve(home_seed)
        found = [q for q in (first, second) if q is not None]
        if len(found) == 2 and np.allclose(first, second, atol=1e-2):
            found = found[:1]
        if not found:
            # mink's solve can stall in a narrow band of tool turns where its limits meet (the left
            # arm over a glasses cell, the fingers at -10 to -6 degrees): from home it reaches the
            # pose turned a little about the tool's axis, and from there the pose itself.
            found = [q for q in (self._solve_by_way_of_turn(home_seed, position, rotation, site, turn)
                                 for turn in SEED_TURNS) if q is not None][:1]
        if not found:
            raise SkillFailure("ik", str(errors[-1]))
        if first_clear:
            yield from found[1:]
        else:
            yield from sorted(found, key=lambda q: self.hit([q]) is not None)

    def quickest_down(self, poses: list[tuple[np.ndarray, np.ndarray]], down: float, site: int | None = None) -> int:
        """Of tool `site`'s poses, the index of the one from which a straight line `down` m down is
        quickest (solved from where the arm is), the first unless another saves `DOWN_SAVING_S`: a
        line that passes near a singularity of the arm crawls all the way (the glass's 15 cm into its
        cell 1, 2 s at AccSet 50 %), and the first is the pose the skill was made for."""
        name, best, quickest = self._site_name(site), 0, float("inf")
        for index, (position, rotation) in enumerate(poses):
            q = self.solve_or_none(position, rotation, name)
            if q is None or self.hit([q]) is not None:
                continue
            qpos = self.data.qpos.copy()
            qpos[self.arm.qpos_adr] = q
            try:
                duration = plan_tcp_line(self.cell.ik, qpos, self.arm.side, position - [0.0, 0.0, down], rotation,
                                         site=name, limits=self.limits).duration
            except MotionError:
                continue
            if duration < quickest - (DOWN_SAVING_S if index and not best else 0.0):
                best, quickest = index, duration
        return best

    def _solve_by_way_of_turn(self, seed: np.ndarray, position: np.ndarray, rotation: np.ndarray, site: str | None,
                              turn: float) -> np.ndarray | None:
        """The pose solved from the solution (from `seed`) of the same pose turned `turn` rad about
        the tool's axis; None where either fails."""
        try:
            turned = self.cell.ik.solve_pose(seed, self.arm.side, position,
                                             rotation @ _about(np.array([0.0, 0.0, 1.0]), turn), site=site)
            via = seed.copy()
            via[self.arm.qpos_adr] = turned
            return self.cell.ik.solve_pose(via, self.arm.side, position, rotation, site=site)
        except MotionError:
            return None

    def solve_or_none(self, position: np.ndarray, rotation: np.ndarray, site: str | None) -> np.ndarray | None:
        """The arm's joints for a tool pose (site by name, the TCP's by default), solved from where
        it is; None where IK finds none."""
        try:
            return self.cell.ik.solve_pose(self.data.qpos, self.arm.side, position, rotation, site=site)
        except MotionError:
            return None

    def reachable(self, position: np.ndarray, rotations: list[np.ndarray], site: int) -> list[np.ndarray]:
        """The rotations of tool `site` at `position` that IK reaches, from where the arm is or from
        `home` (as a move's goal is solved: an arm waiting over a hand-off is seeded far from a pose
        turned over under it), those whose pose is itself clear of the cell first."""
        name = self._site_name(site)
        home_seed = self._home_seed()

        def solve(rotation: np.ndarray) -> np.ndarray | None:
            q = self.solve_or_none(position, rotation, name)
            if q is None:
                try:
                    q = self.cell.ik.solve_pose(home_seed, self.arm.side, position, rotation, site=name)
                except MotionError:
                    return None
            return q

        solved = [(r, solve(r)) for r in rotations]
        return [r for r, q in sorted((s for s in solved if s[1] is not None),
                                     key=lambda s: self.hit([s[1]]) is not None)]

    def hold_out(self, position: np.ndarray, rotation: np.ndarray, axis: np.ndarray, site: int) -> np.ndarray | None:
        """The rotation of tool `site`, at `position`, turned from `rotation` about `axis` (any turn
        will do: a piece held out on a frame's axis), whose arm stays highest over the cell, among
        those from which it can go straight home once it has let go; None where there is none."""
        candidates = []
        for turn in np.radians(np.arange(0.0, 360.0, 45.0)):
            turned = _about(axis, turn) @ rotation
            q = self.solve_or_none(position, turned, self._site_name(site))
            # Held out, the arm is pushed on by the other one: it keeps more room to the cell.
            if q is None or self.hit([q], clearance=HOLD_OUT_CLEARANCE) is not None:
                continue
            back = plan_joint_move(q, self.cell.home_q(self.arm.side), self.limits)
            if self.hit(samples(back), empty_handed=True) is None:
                candidates.append((self.cell.lowest_link(self.arm.side, q), turned))
        return max(candidates, key=lambda c: c[0])[1] if candidates else None

    def roomier_elbow(self) -> list[JointTrajectory]:
        """The move to the same tool pose with the elbow turned (the arm's redundancy) so that no
        joint but the flange is within JOINT_ROOM of its limit, where IK finds such a pose and a
        clear way there (screwing drives the shoulder, and a joint held at its limit leaves the
        others short of the twist); none otherwise."""
        low, high = self.arm.joint_range.T

        def room(q: np.ndarray) -> float:
            return float(np.minimum(q - low, high - q)[:-1].min())

        if room(self.arm.q_ref) >= JOINT_ROOM:
            return []
        seed = self.data.qpos.copy()
        seed[self.arm.qpos_adr] = np.clip(self.arm.q_ref, low + JOINT_ROOM, high - JOINT_ROOM)
        position, rotation = self.arm.site_pose(self.data, self.arm.tcp_site)
        try:
            roomier = self.cell.ik.solve_pose(seed, self.arm.side, position, rotation)
        except MotionError:
            return []
        if room(roomier) <= room(self.arm.q_ref):
            return []
        try:
            return self.first_clear([[roomier]])
        except SkillFailure:
            return []

    # ---- collisions ------------------------------------------------------------------------------

    def hit(self, configurations: list[np.ndarray], clearance: float = PLANNING_CLEARANCE,
            empty_handed: bool = False, times: np.ndarray | None = None) -> Hit | None:
        """The first contact of the arm, and of what is in its hand (unless it will have let go),
        along joint positions; None when clear. With `times` (s from now, one per position), the
        other arm is where the motion it follows puts it then (`Arm.reserve`), otherwise where it is now."""
        held = frozenset() if self.in_hand is None or empty_handed else self._held()
        return self.cell.path_collision(self.arm.side, configurations, self._carried() | held, clearance, held,
                                        self._other_arm_at(times))

    def _held(self) -> frozenset[int]:
        """What goes with the hand: the piece in it, what is attached to it, and the loose pieces
        resting in or on them (a manual in a carried glass is no obstacle where it was)."""
        group = self.cell.assembly.group(self.in_hand, tethered=False)
        return frozenset(group | self.cell.riders(set(group)))

    def _other_arm_at(self, times: np.ndarray | None) -> list[np.ndarray] | None:
        """The other arm's joints `times` s from now where it follows a motion; None: where it is."""
        other = self._other_arm
        if times is None or not other.moving(self.data.time):
            return None
        return [other.reserved_at(self.data.time + t) for t in times]

    @property
    def _other_arm(self) -> Arm:
        return self.cell.other_arm(self.arm)

    def _carried(self) -> set[int]:
        """What the arm may touch on the way: the piece in the hand and the ones the sub-action
        moves, with whatever is attached to them."""
        carried: set[int] = set()
        for body in (*self.handled, *([self.in_hand] if self.in_hand is not None else [])):
            carried |= self.cell.assembly.group(body)
        return carried - self._avoiding

    def _site_name(self, site: int | None) -> str | None:
        return None if site is None else self.cell.model.site(site).name

    def _home_seed(self) -> np.ndarray:
        """The full qpos with this arm at `home`: the other seed of a pose's IK."""
        qpos = self.data.qpos.copy()
        qpos[self.arm.qpos_adr] = self.cell.home_q(self.arm.side)
        return qpos

    def _reference_qpos(self) -> np.ndarray:
        """The full qpos with this arm at its commanded reference (a line starts where it is told to be)."""
        qpos = self.data.qpos.copy()
        qpos[self.arm.qpos_adr] = self.arm.q_ref
        return qpos
