"""Executes sub-actions in the simulated cell: each starts the control tick the sub-actions it waits
for have ended and its sub-agents are free (the arms in physics, concurrently; the human
kinematically), is watched while it runs and is checked from the simulated state when it ends. A
failure names the sub-action, the product and the cause; it ends only its own sub-action, and what
waits for it never starts. One step of the synchronous schedule is the case where all start at once."""

from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace

import numpy as np

from cell.arm import Arm
from cell.ahead import Driven
from cell.human import HumanHand
from cell.simulation import CellSim
from cell.skills import ArmSkills, Skill, SkillFailure
from cell.subactions import PieceResult, SkillBook, SkillsError, SubAction

# A sub-action still running after this much simulated time has failed (cause: timeout).
SUB_ACTION_TIMEOUT = 60.0
# Joints may sit this far (rad) past a limit inside MuJoCo's soft limit before it counts as a violation.
JOINT_LIMIT_TOLERANCE = 0.01
MAX_SPEED = 200.0  # rad/s or m/s: beyond this the simulation has gone unstable (a light piece yanked
# by a tether spins at tens of rad/s)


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

    @property
    def verdict(self) -> str:
        """How it ended, as the recordings and the tables say it."""
        return "done" if self.ok else f"FAILED ({self.cause}: {self.detail})"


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
        position_mm = book.position_tolerance_mm if result.position_mm is None else result.position_mm
        tilt_deg = book.tilt_tolerance_deg if result.tilt_deg is None else result.tilt_deg
        if distance > position_mm or tilt > tilt_deg:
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
    """(cause, detail) of the first result the simulated state does not show, or None when all hold;
    `before` holds where pieces were when it started (any piece moved without being handled fails it)."""
    handled = set()
    for result in sub_action.results:
        handled |= cell.assembly.group(cell.piece_body(result.piece, product, agent))
        problem = result_problem(cell, book, result, product, agent)
        if problem is not None:
            return problem
    # A loose piece in or on a handled one (the manual in a glass) goes where that one goes.
    handled |= cell.riders(handled)
    own = set(cell.product_bodies(product))
    for body, position in before.items():
        moved = float(np.linalg.norm(cell.data.xpos[body] - position)) * 1e3
        if body not in handled and moved > book.position_tolerance_mm:
            if body not in own:  # a shaker boxed before, a piece waiting in another cell
                return "collision", f"{cell.model.body(body).name}, of another product, moved {moved:.1f} mm"
            return "dropped", f"{cell.model.body(body).name} moved {moved:.1f} mm without being handled"
    return None


def _moved_bodies(cell: CellSim, sub_action: SubAction, product: int, agent: str) -> set[int]:
    """The bodies a sub-action moves: its pieces and whatever is attached to them."""
    moved = set()
    for piece in sub_action.pieces:
        moved |= cell.assembly.group(cell.piece_body(piece, product, agent))
    return moved


def _moved_beside(cell: CellSim, book: SkillBook, jobs: list["Job"], beside: set[int]) -> set[int]:
    """The bodies the jobs `beside` one moved: theirs, and the loose pieces resting in or on them."""
    moved = set()
    for other in beside:
        moved |= _moved_bodies(cell, book.sub_action(jobs[other].sub_action), jobs[other].product,
                               jobs[other].agents[0])
    return moved | cell.riders(moved)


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


@dataclass(frozen=True)
class Job:
    """One sub-action of a schedule: the sub-agents that execute it together (both arms, for a
    bimanual one), the jobs (indices) that must have ended well before it starts, and the human's
    duration when a human executes it."""

    sub_action: str
    agents: tuple[str, ...]
    after: tuple[int, ...] = ()
    human_seconds: float | None = None
    # The product it works on, where the jobs are of several (None: the one `execute_jobs` is given),
    # and the jobs that must have started before it does (a fixture freed as its piece is taken away).
    product: int | None = None
    after_start: tuple[int, ...] = ()


@dataclass
class _Running:
    """A started job: its executions, what the product looked like when it started, and the jobs
    that ran beside it (whose pieces may move without being its failure)."""

    executions: list[Execution]
    before: dict[int, np.ndarray]
    beside: set[int] = field(default_factory=set)


def sub_action_groups(assignment: dict[str, str]) -> dict[str, tuple[str, ...]]:
    """One step's sub-actions and who executes each (an arm pair given one sub-action does it
    together), in the order of the assignment."""
    agents_of: dict[str, list[str]] = {}
    for agent, name in assignment.items():
        agents_of.setdefault(name, []).append(agent)
    return {name: tuple(agents) for name, agents in agents_of.items()}


def execute_step(cell: CellSim, book: SkillBook, assignment: dict[str, str], product: int,
                 human_durations: dict[str, float] | None = None,
                 timeout: float = SUB_ACTION_TIMEOUT) -> list[Execution]:
    """Run one MDP step: every (agent → sub-action) of `assignment` starts now; returns, one
    execution per agent, when all have ended."""
    jobs = [Job(name, agents, human_seconds=next(
        ((human_durations or {}).get(a) for a in agents if cell.agents.side(a) is None), None))
        for name, agents in sub_action_groups(assignment).items()]
    executions = execute_jobs(cell, book, jobs, product, timeout)
    order = {agent: k for k, agent in enumerate(assignment)}
    return sorted((e for job in executions for e in job), key=lambda e: order[e.agent])


def execute_jobs(cell: CellSim, book: SkillBook, jobs: list[Job], product: int | None,
                 timeout: float = SUB_ACTION_TIMEOUT,
                 on_start: Callable[[int, list[Execution]], None] = lambda index, executions: None
                 ) -> list[list[Execution]]:
    """Run `jobs` on `product` (each job that names no product of its own: all of them name one where
    several products are built at once), each as soon as the jobs it waits for have ended well and
    those it waits to see started have started (and its sub-agents are free: the jobs of one
    sub-agent must wait for each other); returns each job's executions (none for a job that never
    started) once nothing runs any more. `on_start` is told each job that starts, with its
    executions (their ends are set as they end)."""
    events = job_events(cell, book, jobs, product, timeout, on_start)
    while True:
        try:
            next(events)
        except StopIteration as done:
            return done.value


def job_events(cell: CellSim, book: SkillBook, jobs: list[Job], product: int | None,
               timeout: float = SUB_ACTION_TIMEOUT,
               on_start: Callable[[int, list[Execution]], None] = lambda index, executions: None
               ) -> Generator[set[int], list[Job] | None, list[list[Execution]]]:
    """`execute_jobs` as events: it yields the indices of the jobs that have just ended (well or
    not) and takes more jobs to run (indexed after those before), which start in the control tick
    the yield was in when they are ready then: a dispatcher that decides whenever a sub-agent becomes
    free. Closed before its end, it stops what still runs."""
    jobs = [job if job.product is not None else replace(job, product=product) for job in jobs]
    results: list[list[Execution]] = [[] for _ in jobs]
    finished: set[int] = set()  # ended well
    pending = set(range(len(jobs)))
    running: dict[int, _Running] = {}
    active: dict[str, tuple[Execution, Skill, int]] = {}  # by sub-agent: what it is doing now
    watched: dict[str, tuple[frozenset[int], set[int]]] = {}  # arm, may touch

    def add(more: list[Job] | None) -> None:
        for job in more or ():
            pending.add(len(jobs))
            jobs.append(job if job.product is not None else replace(job, product=product))
            results.append([])

    try:
        while True:
            ticked: set[tuple[str, int]] = set()  # (sub-agent, job) ticked in this control tick
            while True:  # a job starts in the tick its last predecessor ends
                for index in sorted(pending):
                    job = jobs[index]
                    if _ready(job, finished, pending) and not any(a in active for a in job.agents):
                        pending.discard(index)
                        run = _start(cell, book, job, index, active, watched)
                        on_start(index, run.executions)
                        for other in running:
                            running[other].beside.add(index)
                            run.beside.add(other)
                        running[index] = run
                        results[index] = run.executions
                ended = _finish_ended(cell, book, jobs, running, active, finished) if _tick(cell, active, ticked) else set()
                if ended:
                    add((yield ended))
                if not ended or not any(_ready(jobs[i], finished, pending) for i in pending):
                    break
            if not active:
                break
            cell.step()
            if _watch(cell, active, watched, timeout) or _run_planned(cell, active, watched, timeout):
                ended = _finish_ended(cell, book, jobs, running, active, finished)
                if ended:
                    add((yield ended))
    finally:
        for agent in list(active):
            _drop(active, agent)
    return results


def _ready(job: Job, finished: set[int], pending: set[int]) -> bool:
    """Whether what the job waits for has ended well, and what it waits to see started has started."""
    return finished.issuperset(job.after) and pending.isdisjoint(job.after_start)


def _run_planned(cell: CellSim, active: dict, watched: dict, timeout: float) -> bool:
    """The control ticks ahead whose commands every running skill has planned (no skill need run,
    so none ends and none starts), stepped without the attachments' update and the watch for as
    long as the state shows that neither would do anything: no watch alarm, no attachment that
    could switch on, no speed past the bound, no deadline passed. The first tick that shows
    something gets both, as every tick does; True if a sub-agent failed there."""
    skills = [skill for _, skill, _ in active.values()]
    if not skills:
        return False
    data = cell.data
    deadline = min(execution.start for execution, _, _ in active.values()) + timeout
    while all(skill.planned for skill in skills):
        for skill in skills:
            skill.advance(data)
        cell.step_physics()
        if data.time <= deadline and np.abs(data.qvel).max() < MAX_SPEED and cell.quiet():
            cell.log_step()
            continue
        cell.check_step()
        return _watch(cell, active, watched, timeout)
    return False


def _start(cell: CellSim, book: SkillBook, job: Job, index: int, active: dict, watched: dict) -> _Running:
    sub_action, product = book.sub_action(job.sub_action), job.product
    start = cell.data.time
    executions = []
    for agent in job.agents:
        execution = Execution(agent, job.sub_action, product, start)
        side = cell.agents.side(agent)
        if side is not None:
            if agent not in sub_action.arms:
                raise SkillsError(book.source, f"no steps for {agent}, whom the schedule gives it",
                                  f"[{job.sub_action}]")
            arm = cell.arms[side]
            handled = tuple(cell.piece_body(piece, product, agent) for piece in sub_action.pieces)
            skill = Driven(ArmSkills(cell, arm, product, agent, handled).run(sub_action.arms[agent]))
            allowed = _allowed_bodies(cell, sub_action, product, agent)
            cell.watch(side, allowed)
            watched[agent] = (arm.bodies, allowed)
        else:
            if job.human_seconds is None:
                raise KeyError(f"no duration of {agent} for {job.sub_action}")
            skill = Driven(HumanHand(cell, agent).perform(sub_action, product, job.human_seconds))
        executions.append(execution)
        active[agent] = (execution, skill, index)
    # Every piece, not only this product's: knocking a boxed shaker or a waiting piece is a failure too.
    before = {body: cell.data.xpos[body].copy() for body in cell.piece_bodies()}
    return _Running(executions, before)


def _tick(cell: CellSim, active: dict, ticked: set[tuple[str, int]]) -> bool:
    """One control tick of every running skill not yet ticked in this control tick (a sub-agent's
    next job, started in the step its last one ended, ticks in that step too); True if one ended."""
    ended = False
    for agent, (execution, skill, index) in list(active.items()):
        if (agent, index) in ticked:
            continue
        ticked.add((agent, index))
        try:
            skill.tick(cell.data)
        except StopIteration:
            execution.end, execution.ok = cell.data.time, True
            del active[agent]
            ended = True
        except SkillFailure as failure:
            execution.fail(failure.cause, failure.detail, cell.data.time)
            del active[agent]
            ended = True
    return ended


def _finish_ended(cell: CellSim, book: SkillBook, jobs: list[Job], running: dict[int, _Running],
                  active: dict, finished: set[int]) -> set[int]:
    """Check every job whose sub-agents have all ended; a bimanual one fails as one (the other arm
    stops where it is: it would wait forever for a hand-off that cannot come); the jobs that ended."""
    ended: set[int] = set()
    for index, run in list(running.items()):
        failed = next((e for e in run.executions if e.cause is not None), None)
        if failed is not None:
            for execution in run.executions:
                if execution is not failed:
                    if execution.agent in active and active[execution.agent][2] == index:
                        _drop(active, execution.agent)
                    execution.fail(failed.cause, f"{failed.agent}: {failed.detail}",
                                   cell.data.time if execution.end is None else execution.end)
        if any(e.agent in active and active[e.agent][2] == index for e in run.executions):
            continue
        del running[index]
        ended.add(index)
        if failed is None:
            # Pieces handled by the jobs that ran beside it may move too.
            moved = _moved_beside(cell, book, jobs, run.beside)
            problem = check_results(cell, book, book.sub_action(jobs[index].sub_action), jobs[index].product,
                                    jobs[index].agents[0],
                                    {b: p for b, p in run.before.items() if b not in moved})
            if problem is None:
                finished.add(index)
            else:
                for execution in run.executions:
                    execution.ok = False
                    execution.cause, execution.detail = problem
    return ended


def _watch(cell: CellSim, active: dict, watched: dict, timeout: float) -> bool:
    """Per control tick: unwanted contacts of the working arms and joint limits in any of its physics
    steps (the cell's watch sensors), stability and time (a divergence does not heal, a deadline
    stays passed: the tick's end shows them); True if a sub-agent failed."""
    failed = False
    data = cell.data
    # One reduction per step; which joint it was only once it happened (NaN counts as too fast).
    speeds = np.abs(data.qvel)
    fast = [] if speeds.max() < MAX_SPEED else np.flatnonzero(~(speeds < MAX_SPEED))
    # Both arms' contacts and joints in one test; each watched arm's own only when it shows something.
    alarm = bool(watched) and cell.watch_alarm()
    for agent, (execution, _, _) in list(active.items()):
        if len(fast):
            joint = cell.model.joint(int(cell.model.dof_jntid[fast[0]])).name
            execution.fail("instability", f"the simulation diverged ({joint} at "
                                          f"{abs(data.qvel[fast[0]]):.0f} per s)", data.time)
        elif data.time > execution.start + timeout:
            execution.fail("timeout", f"still running after {timeout:.0f} s", data.time)
        elif alarm and agent in watched:
            bodies, allowed = watched[agent]
            side = cell.agents.side(agent)
            arm = cell.arms[side]
            if cell.touched_outside(side):
                _fail_contact(cell, execution, agent, arm, bodies, allowed)
            if cell.joint_limit_violation(side) > JOINT_LIMIT_TOLERANCE:
                execution.fail("joint limit", f"{agent} past a joint limit", data.time)
        if execution.cause is not None:
            _drop(active, agent)
            failed = True
    return failed


def _fail_contact(cell: CellSim, execution: Execution, agent: str, arm: Arm, bodies: frozenset[int],
                  allowed: set[int]) -> None:
    """Fail an arm that touched what it must not, named by the contact where the tick's last step
    still shows it (a contact of fewer steps is named by the arm alone)."""
    time = cell.data.time
    for mine, other in cell.contacts_with(bodies):
        if other not in allowed:
            # The two arms meeting is the failure concurrent work must never show: named apart.
            other_arm = any(other in a.bodies for a in cell.arms.values() if a is not arm)
            execution.fail("arm contact" if other_arm else "collision",
                           f"{agent} ({cell.model.body(mine).name}) touched {cell.model.body(other).name} at "
                           f"{time - execution.start:.2f} s", time)
            return
    execution.fail("arm contact" if cell.touched_other_arm(arm.side) else "collision",
                   f"{agent} touched something outside its sub-action for under "
                   f"{1e3 * cell.control_dt:.0f} ms at {time - execution.start:.2f} s", time)


def _drop(active: dict, agent: str) -> None:
    """Stop a sub-agent's skill before its end: closed, so that what it changed for a while (a
    human's carried pieces without collisions, an arm's busy flag) is put back at once."""
    _, skill, _ = active.pop(agent)
    skill.close()
