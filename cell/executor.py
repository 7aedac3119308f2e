"""Executes one step of a schedule in the simulated cell: every sub-agent's sub-action at once (the
arms in physics, concurrently; the human kinematically), watched while it runs and checked from the
simulated state when it ends. A failure names the sub-action, the product and the cause; it ends
only its own sub-action."""

from dataclasses import dataclass

import numpy as np

from cell.agents import AGENT_ARMS, HUMAN
from cell.human import HumanHand
from cell.simulation import CellSim
from cell.skills import ArmSkills, Skill, SkillFailure
from cell.subactions import PieceResult, SkillBook, SkillsError, SubAction

# A sub-action still running after this much simulated time has failed (cause: timeout).
STEP_TIMEOUT = 60.0
# Joints may sit this far (rad) past a limit inside MuJoCo's soft limit before it counts as a violation.
JOINT_LIMIT_TOLERANCE = 0.01
MAX_SPEED = 200.0  # rad/s or m/s: beyond this the simulation has gone unstable (a light piece yanked
# by its leash spins at tens of rad/s)


@dataclass
class Execution:
    """One sub-agent's part of one step; `end` is when it finished, at rest, or failed."""

    agent: str
    sub_action: str
    product: int
    start: float
    end: float | None = None
    ok: bool = False
    cause: str | None = None
    detail: str | None = None

    @property
    def duration(self) -> float | None:
        return None if self.end is None else self.end - self.start

    def fail(self, cause: str, detail: str, time: float) -> None:
        if self.cause is None:
            self.ok, self.cause, self.detail, self.end = False, cause, detail, time


def pose_error(cell: CellSim, body: int, frame: str, height: float, product: int,
                agent: str, flipped: bool) -> tuple[float, float]:
    """Distance (mm) of a piece's origin from `height` over a frame, and the angle (deg) between the
    piece's z axis and the frame's (or its opposite, for a piece turned over)."""
    position, rotation = cell.frame(frame, product, agent)
    distance = float(np.linalg.norm(cell.data.xpos[body] - position - height * rotation[:, 2])) * 1e3
    alignment = float(cell.data.xmat[body].reshape(3, 3)[:, 2] @ rotation[:, 2]) * (-1.0 if flipped else 1.0)
    return distance, float(np.degrees(np.arccos(np.clip(alignment, -1.0, 1.0))))


def result_problem(cell: CellSim, book: SkillBook, result: PieceResult, product: int, agent: str | None,
                   place: bool = True) -> tuple[str, str] | None:
    """(cause, detail) when the simulated state does not show one result of a sub-action, or None;
    without `place`, only its attachments (a piece assembled and carried on leaves its place)."""
    body = cell.piece_body(result.piece, product, agent)
    name = cell.model.body(body).name
    if place and result.at is not None:
        distance, tilt = pose_error(cell, body, result.at, result.height, product, agent, result.flipped)
        if (distance > (result.position_mm or book.position_tolerance_mm)
                or tilt > (result.tilt_deg or book.tilt_tolerance_deg)):
            return "misplaced", f"{name} {distance:.1f} mm from {result.at}, tilted {tilt:.1f}°"
    if result.attached_to is not None:
        parent = cell.piece_body(result.attached_to, product, agent)
        if not cell.assembly.is_attached(body, parent):
            return "not attached", f"{name} is not attached to {cell.model.body(parent).name}"
    if result.screwed_on is not None:
        carrier = cell.thread_name(result.screwed_on, product)
        progress = cell.assembly.thread_progress(carrier, cell.data)
        if not cell.assembly.is_home(carrier, cell.data):
            return "thread not engaged", f"{name} screwed {100 * progress:.0f} % of the thread"
    return None


def check_results(cell: CellSim, book: SkillBook, sub_action: SubAction, product: int, agent: str,
                  before: dict[int, np.ndarray]) -> tuple[str, str] | None:
    """(cause, detail) of the first result the simulated state does not show, or None when all hold."""
    handled = set()
    for result in sub_action.results:
        handled |= cell.assembly.group(cell.piece_body(result.piece, product, agent))
        problem = result_problem(cell, book, result, product, agent)
        if problem is not None:
            return problem
    # A loose piece in or on a handled one (the manual in a glass) goes where that one goes.
    resting_on_handled = set()
    for _, other in cell.contacts_with(frozenset(handled)):
        resting_on_handled |= cell.assembly.group(other)
    for body, position in before.items():
        moved = float(np.linalg.norm(cell.data.xpos[body] - position)) * 1e3
        if body not in handled | resting_on_handled and moved > book.position_tolerance_mm:
            return "dropped", f"{cell.model.body(body).name} moved {moved:.1f} mm without being handled"
    return None


def _moved_bodies(cell: CellSim, sub_action: SubAction, product: int, agent: str) -> set[int]:
    """The bodies a sub-action moves: its pieces and whatever is attached to them."""
    moved = set()
    for piece in sub_action.pieces:
        moved |= cell.assembly.group(cell.piece_body(piece, product, agent))
    return moved


def _allowed_bodies(cell: CellSim, sub_action: SubAction, product: int, agent: str) -> set[int]:
    """What an arm may touch while doing a sub-action: its pieces, what they are attached to, and
    the frames it presses or places on."""
    allowed = _moved_bodies(cell, sub_action, product, agent)
    for step in sub_action.arms.get(agent, ()):
        for key in ("piece", "at"):
            value = step.args.get(key)
            if isinstance(value, str):
                body = (cell.piece_body(value, product, agent) if key == "piece"
                        else cell.frame_body(value, product, agent))
                allowed |= cell.assembly.group(body)
    return allowed


def execute_step(cell: CellSim, book: SkillBook, assignment: dict[str, str], product: int,
                 human_durations: dict[str, float] | None = None,
                 timeout: float = STEP_TIMEOUT) -> list[Execution]:
    """Run one MDP step: every (agent → sub-action) of `assignment` starts now; returns when all end."""
    start = cell.data.time
    before = {body: cell.data.xpos[body].copy() for body in cell.product_bodies(product)}
    runs: dict[str, tuple[Execution, Skill]] = {}
    watched: dict[str, tuple[frozenset[int], set[int]]] = {}
    for agent, name in assignment.items():
        sub_action = book.sub_action(name)
        execution = Execution(agent, name, product, start)
        if agent in AGENT_ARMS:
            if agent not in sub_action.arms:
                raise SkillsError(book.source, f"no steps for {agent}, whom the schedule gives it", f"[{name}]")
            arm = cell.arms[AGENT_ARMS[agent]]
            handled = tuple(cell.piece_body(piece, product, agent) for piece in sub_action.pieces)
            skill = ArmSkills(cell, arm, product, agent, handled).run(sub_action.arms[agent])
            watched[agent] = (arm.bodies, _allowed_bodies(cell, sub_action, product, agent))
        elif agent == HUMAN:
            duration = (human_durations or {}).get(agent)
            if duration is None:
                raise KeyError(f"no human duration for {name}")
            skill = HumanHand(cell).perform(sub_action, product, duration)
        else:
            raise KeyError(f"unknown sub-agent {agent}")
        runs[agent] = (execution, skill)
    active = dict(runs)
    while active:
        for agent, (execution, skill) in list(active.items()):
            try:
                next(skill)
            except StopIteration:
                execution.end, execution.ok = cell.data.time, True
                del active[agent]
            except SkillFailure as failure:
                execution.fail(failure.cause, failure.detail, cell.data.time)
                del active[agent]
        if not active:  # the step ends when its last sub-action does
            break
        cell.step()
        _watch(cell, runs, watched, active, start + timeout)
        _stop_partners_of_failed(cell, runs, active)
    _check_all(cell, book, runs, product, before)
    return [execution for execution, _ in runs.values()]


def _stop_partners_of_failed(cell: CellSim, runs: dict, active: dict) -> None:
    """A bimanual sub-action fails as one: the other arm stops where it is (it would wait forever
    for a hand-off that cannot come)."""
    failed = {e.sub_action: e for e, _ in runs.values() if e.cause is not None}
    for agent in list(active):
        execution = runs[agent][0]
        partner = failed.get(execution.sub_action)
        if partner is not None:
            execution.fail(partner.cause, f"{partner.agent}: {partner.detail}", cell.data.time)
            del active[agent]


def _watch(cell: CellSim, runs: dict, watched: dict, active: dict, deadline: float) -> None:
    """Per physics step: unwanted contacts of the working arms, joint limits, stability, time."""
    data = cell.data
    # One reduction per step; which joint it was only once it happened (NaN counts as too fast).
    speeds = np.abs(data.qvel)
    fast = [] if speeds.max() < MAX_SPEED else np.flatnonzero(~(speeds < MAX_SPEED))
    for agent in list(active):
        execution = runs[agent][0]
        if len(fast):
            joint = cell.model.joint(int(cell.model.dof_jntid[fast[0]])).name
            execution.fail("instability", f"the simulation diverged ({joint} at "
                                          f"{abs(data.qvel[fast[0]]):.0f} per s)", data.time)
        elif data.time > deadline:
            execution.fail("timeout", f"still running after {deadline - execution.start:.0f} s", data.time)
        elif agent in watched:
            bodies, allowed = watched[agent]
            arm = cell.arms[AGENT_ARMS[agent]]
            for mine, other in cell.contacts_with(bodies):
                if other not in allowed:
                    # The two arms meeting is the failure concurrent work must never show: named apart.
                    other_arm = any(other in a.bodies for a in cell.arms.values() if a is not arm)
                    cause = "arm contact" if other_arm else "collision"
                    execution.fail(cause, f"{agent} ({cell.model.body(mine).name}) touched "
                                          f"{cell.model.body(other).name} at {data.time - execution.start:.2f} s",
                                   data.time)
                    break
            if arm.joint_limit_violation(data) > JOINT_LIMIT_TOLERANCE:
                execution.fail("joint limit", f"{agent} past a joint limit", data.time)
        if execution.cause is not None:
            del active[agent]


def _check_all(cell: CellSim, book: SkillBook, runs: dict, product: int, before: dict) -> None:
    """The success check of each sub-action once every agent has ended (a bimanual one once)."""
    by_sub_action: dict[str, list[Execution]] = {}
    for execution, _ in runs.values():
        by_sub_action.setdefault(execution.sub_action, []).append(execution)
    for name, executions in by_sub_action.items():
        if any(not e.ok for e in executions):
            failed = next(e for e in executions if not e.ok)
            for e in executions:
                e.fail(failed.cause, failed.detail, cell.data.time)
            continue
        # Pieces handled by the other sub-actions of this step may move too.
        handled = set()
        for other, other_runs in by_sub_action.items():
            if other != name:
                handled |= _moved_bodies(cell, book.sub_action(other), product, other_runs[0].agent)
        problem = check_results(cell, book, book.sub_action(name), product, executions[0].agent,
                                {b: p for b, p in before.items() if b not in handled})
        if problem is not None:
            for e in executions:
                e.ok = False
                e.cause, e.detail = problem
