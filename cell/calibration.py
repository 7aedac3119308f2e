"""Duration calibration: every robot sub-action, per arm, executed in physics in every warehouse
cell, from the WIP it needs; the simulated times become a durations table that `plan` and `train`
read unchanged.

The WIP a sub-action starts from is the first state of the compiled MDP in which the workflow
admits it, reached by a shortest path of the MDP's steps, and built two ways (the setup's
simulated time is not counted):
- by the human, kinematically (the hand of `cell/human.py`): every sub-action on the way applied
  as its result says, an ideal setup;
- by the robots, in physics, where the workflow lets an arm do a step's sub-actions (the human's
  the others, kinematically), each step as a step of a played schedule: a skill that works only
  from an ideal setup fails here, as it would in playback. Where no arm builds anything on the way
  (the first sub-actions) the two setups are one, and run once.
The runs of one cell and run number share their setups: the state after each setup step is built
once, kept, and restored for every later run that starts with the same steps.
"""

import shutil
import tempfile
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from cell.agents import BUILDERS, CellAgents
from cell.executor import Execution, execute_step
from cell.layout import Layout
from cell.simulation import CellSim, CellState
from cell.skills import ACTIVITIES, time_split
from cell.subactions import SkillBook
from twin.durations import DurationTable, read_durations
from twin.errors import OutputFileError
from twin.mdp import WAIT, AssemblyMDP
from twin.parallel import parallel_map
from twin.rrd import RecordingParts, record_in_memory

# Each piece the human carries in a setup takes this long: fast, since the setup is not timed.
SETUP_SECONDS_PER_SUB_ACTION = 1.5
SETTLE_SECONDS = 0.3

# A setup: its steps, each the (sub-agent, sub-action) pairs that start together.
Setup = tuple[tuple[tuple[str, str], ...], ...]


@dataclass(frozen=True)
class RunTask:
    """One calibration run: a sub-action by its arm(s), in one cell, the `run`-th time there, from
    the WIP `setup` builds (`built_by` the human or the robots)."""

    sub_action: str
    agents: tuple[str, ...]
    cell: int
    run: int
    setup: Setup
    perturb_mm: float
    perturb_deg: float
    seed: int
    built_by: str = "human"


@dataclass
class RunResult:
    task: RunTask
    executions: list[Execution]
    sim_time: float  # the timed execution
    physics_wall: float  # wall time of MuJoCo's steps in the timed part
    total_sim_time: float  # what this run simulated: the untimed setup (where it built it) and settling too
    # Where each arm's timed execution went, by cell.skills.ACTIVITIES (s), for those that ended well.
    splits: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class CalibrationRow:
    """One sub-action and arm over every run: the durations table's row (both setups' runs), each
    setup's durations apart, and what went wrong."""

    sub_action: str
    agent: str
    durations: list[float] = field(default_factory=list)
    runs: int = 0
    failures: list[dict[str, object]] = field(default_factory=list)
    by_setup: dict[str, list[float]] = field(default_factory=dict)
    runs_by_setup: dict[str, int] = field(default_factory=dict)
    # Each successful run's time split (cell.skills.ACTIVITIES), in the order of `durations`.
    splits: list[dict[str, float]] = field(default_factory=list)

    @property
    def mean(self) -> float | None:
        return _mean(self.durations)

    @property
    def var(self) -> float | None:
        if not self.durations:
            return None
        return float(np.var(self.durations, ddof=1)) if len(self.durations) > 1 else 0.0

    def setup_means(self) -> dict[str, float | None]:
        """The mean duration from each kind of setup that ran."""
        return {builder: _mean(self.by_setup.get(builder, [])) for builder in self.runs_by_setup}

    def split_means(self) -> dict[str, float] | None:
        """The mean time per activity over the successful runs that recorded one (their sum is the
        mean of those runs' durations); None where none did."""
        if not self.splits:
            return None
        return {activity: float(np.mean([split.get(activity, 0.0) for split in self.splits]))
                for activity in ACTIVITIES}


def _mean(durations: list[float]) -> float | None:
    return float(np.mean(durations)) if durations else None


def setup_actions(mdp: AssemblyMDP, sub_action: str, agents: tuple[str, ...]) -> list[int]:
    """The actions of a shortest path of the MDP (breadth first from the null WIP) to a state that
    admits `sub_action` by `agents`."""
    columns = [mdp.sub_agents.index(agent) for agent in agents]
    parents: dict[int, tuple[int, int] | None] = {mdp.initial_state: None}
    queue = deque([mdp.initial_state])
    while queue:
        state = queue.popleft()
        for action in mdp.admissible_actions(state):
            vector = mdp.action_vector(int(action))
            if all(vector[c] == sub_action for c in columns):
                actions = []
                while parents[state] is not None:
                    state, previous = parents[state]
                    actions.append(previous)
                return actions[::-1]
            successor = int(mdp.successor[state, action])
            if successor not in parents:
                parents[successor] = (state, int(action))
                queue.append(successor)
    raise KeyError(f"the workflow never admits {sub_action} by {', '.join(agents)}")


def _sub_actions(mdp: AssemblyMDP, action: int) -> list[str]:
    """A step's sub-actions, each once (a bimanual one fills both arms' places in the vector)."""
    return list(dict.fromkeys(s for s in mdp.action_vector(action) if s != WAIT))


def setup_path(mdp: AssemblyMDP, sub_action: str, agents: tuple[str, ...]) -> tuple[tuple[str, ...], ...]:
    """The sub-actions, step by step, of the shortest path to the WIP that admits `sub_action` by
    `agents` (`setup_actions`)."""
    return tuple(dict.fromkeys(tuple(_sub_actions(mdp, a)) for a in setup_actions(mdp, sub_action, agents)))


def human_setup(mdp: AssemblyMDP, sub_action: str, agents: tuple[str, ...], hand: str) -> Setup:
    """The WIP built by the human: every sub-action on the way, one after the other, by `hand`."""
    return tuple(((hand, name),) for step in setup_path(mdp, sub_action, agents) for name in step)


def robot_setup(mdp: AssemblyMDP, sub_action: str, agents: tuple[str, ...],
                cell_agents: CellAgents) -> Setup | None:
    """The same WIPs built as a schedule would build them: each step of the path by the action of
    the workflow that leads to the same WIP and gives the arms the most of its sub-actions (the
    first such action; the other sub-agents' are the human's, kinematically); None where no arm
    builds anything."""
    def by_arms(action: int) -> int:
        return sum(name != WAIT for agent, name in zip(mdp.sub_agents, mdp.action_vector(action))
                   if agent in cell_agents.arms)

    steps, state, arms_work = [], mdp.initial_state, False
    for action in setup_actions(mdp, sub_action, agents):
        following = int(mdp.successor[state, action])
        options = [int(a) for a in mdp.admissible_actions(state) if int(mdp.successor[state, a]) == following]
        chosen = max(options, key=by_arms)  # max keeps the first of equals
        arms_work = arms_work or by_arms(chosen) > 0
        steps.append(tuple((agent, name) for agent, name in zip(mdp.sub_agents, mdp.action_vector(chosen))
                           if name != WAIT))
        state = following
    return tuple(steps) if arms_work else None


def perturb_pieces(cell: CellSim, product: int, max_mm: float, max_deg: float,
                   rng: np.random.Generator) -> None:
    """Move each piece of a product up to `max_mm` in the table's plane and turn it up to `max_deg`."""
    model, data = cell.model, cell.data
    for body in cell.product_bodies(product):
        joint = model.body_jntadr[body]
        address = model.jnt_qposadr[joint]
        radius, angle = max_mm * 1e-3 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        data.qpos[address:address + 2] += radius * np.array([np.cos(angle), np.sin(angle)])
        yaw = np.radians(rng.uniform(-max_deg, max_deg))
        turn = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        quaternion = np.zeros(4)
        mujoco.mju_mulQuat(quaternion, turn, data.qpos[address + 3:address + 7])
        data.qpos[address + 3:address + 7] = quaternion


def _settle(cell: CellSim, seconds: float) -> None:
    end = cell.data.time + seconds
    while cell.data.time < end:
        for arm in cell.arms.values():
            arm.hold(cell.data)
        cell.step()


SetupKey = tuple[object, ...]


def _setup_key(task: RunTask, steps: int) -> SetupKey:
    """What the cell is after the first `steps` setup steps of a task: the same for every task of
    its cell and run (the same pieces, perturbed alike) whose setup starts with the same steps by
    the same sub-agents."""
    return task.cell, task.run, task.perturb_mm, task.perturb_deg, task.seed, task.setup[:steps]


def run_task(cell: CellSim, book: SkillBook, task: RunTask,
             built: dict[SetupKey, CellState] | None = None) -> RunResult:
    """Reset the cell, bring product `task.cell` to the WIP, execute the sub-action and time it.

    With `built`, the states after each prefix of setup steps are kept there, and the longest prefix
    a run shares with one before it is restored instead of simulated again: the simulation goes on
    from a restored state exactly as from the state itself, so the numbers are the same."""
    built_steps = None
    if built is not None:
        built_steps = next((k for k in range(len(task.setup), -1, -1) if _setup_key(task, k) in built), None)
    if built_steps is None:
        cell.reset()
        if task.perturb_mm or task.perturb_deg:
            perturb_pieces(cell, task.cell, task.perturb_mm, task.perturb_deg,
                           np.random.default_rng([task.seed, task.cell, task.run]))
        cell.forward()
        _settle(cell, SETTLE_SECONDS)
        built_steps, simulated_from = 0, 0.0
        if built is not None:
            built[_setup_key(task, 0)] = cell.save()
    else:
        cell.restore(built[_setup_key(task, built_steps)])
        simulated_from = cell.data.time
    for steps, step in enumerate(task.setup[built_steps:], start=built_steps + 1):
        assignment = dict(step)
        humans = {agent: SETUP_SECONDS_PER_SUB_ACTION for agent in assignment if cell.agents.side(agent) is None}
        done = next((e for e in execute_step(cell, book, assignment, task.cell, humans) if not e.ok), None)
        if done is not None:  # the WIP could not be built: the run says so instead of timing anything
            who = "the human's" if cell.agents.side(done.agent) is None else f"{done.agent}'s"
            failed = [Execution(agent, task.sub_action, task.cell, cell.data.time) for agent in task.agents]
            for execution in failed:
                execution.fail("setup", f"{who} {done.sub_action} before it: {done.cause}: {done.detail}",
                               cell.data.time)
            return RunResult(task, failed, 0.0, 0.0, cell.data.time - simulated_from)
        if built is not None:
            built[_setup_key(task, steps)] = cell.save()
    _settle(cell, SETTLE_SECONDS)
    start, physics_start = cell.data.time, cell.physics_seconds
    executions = execute_step(cell, book, {agent: task.sub_action for agent in task.agents}, task.cell)
    splits = {e.agent: time_split(cell, e.agent) for e in executions if e.ok}
    return RunResult(task, executions, cell.data.time - start, cell.physics_seconds - physics_start,
                     cell.data.time - simulated_from, {agent: split for agent, split in splits.items() if split})


def calibration_tasks(mdp: AssemblyMDP, agents: CellAgents, runs: list[tuple[str, tuple[str, ...]]],
                      cells: list[int], runs_per_cell: int, perturb: tuple[float, float], seed: int,
                      builders: tuple[str, ...] = BUILDERS) -> list[RunTask]:
    """The runs of each (sub-action, arms) of `runs` (`SkillBook.robot_runs`), in each cell, from
    the WIP each of `builders` builds (the robots' only where it differs from the human's)."""
    tasks = []
    for sub_action, arms in runs:
        setups = {"human": human_setup(mdp, sub_action, arms, agents.setup_agent),
                  "robot": robot_setup(mdp, sub_action, arms, agents)}
        for builder in builders:
            if setups[builder] is None:
                continue
            for cell in cells:
                for run in range(runs_per_cell):
                    tasks.append(RunTask(sub_action, arms, cell, run, setups[builder], *perturb, seed, builder))
    return tasks


def summarise(results: list[RunResult]) -> list[CalibrationRow]:
    """One row per sub-action and arm, in the order the tasks came."""
    rows: dict[tuple[str, str], CalibrationRow] = {}
    for result in results:
        builder = result.task.built_by
        for execution in result.executions:
            key = (execution.sub_action, execution.agent)
            row = rows.setdefault(key, CalibrationRow(*key))
            row.runs += 1
            row.runs_by_setup[builder] = row.runs_by_setup.get(builder, 0) + 1
            if execution.ok:
                row.durations.append(float(execution.duration))
                row.by_setup.setdefault(builder, []).append(float(execution.duration))
                if execution.agent in result.splits:
                    row.splits.append(result.splits[execution.agent])
            else:
                row.failures.append({"cell": result.task.cell, "run": result.task.run, "setup": builder,
                                     "cause": execution.cause, "detail": execution.detail})
    return list(rows.values())


def durations_toml(rows: list[CalibrationRow], human: DurationTable, header: str) -> str:
    """The calibrated table in the format of `assets/durations/thesis.toml`: robot rows simulated,
    human rows from `human`, sub-actions in the order of the human table."""
    robot = {}
    for row in rows:
        if row.mean is not None:
            robot.setdefault(row.sub_action, {})[row.agent] = (row.mean, row.var)
    names = list(dict.fromkeys([name for name, _ in human.entries] + list(robot)))
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for name in names:
        lines += ["", f"[{name}]"]
        for agent, (mean, var) in robot.get(name, {}).items():
            lines.append(f"{agent} = {{ mean = {mean:.4f}, var = {var:.6f} }}")
        for (sub_action, agent), duration in human.entries.items():
            if sub_action == name:
                lines.append(f"{agent} = {{ mean = {duration.mean:.4f}, var = {duration.var:.4f} }}")
    return "\n".join(lines) + "\n"


# Each run is recorded on the shared time line in a slot of its own, so that runs from different
# worker processes never overlap when their recordings are merged.
RECORDING_SLOT_SECONDS = 120.0
CALIBRATION_APPLICATION_ID = "yumi_cell_calibration"

_worker: dict[str, object] = {}


def write_summary(parts: RecordingParts, results: list[RunResult]) -> None:
    """A part of its own: the table of every run's result, and the layout the recording opens on."""
    import rerun as rr

    from cell.blueprints import calibration_blueprint

    def log(recording: rr.RecordingStream) -> None:
        recording.log("summary", rr.TextDocument(runs_markdown(results), media_type=rr.MediaType.MARKDOWN),
                      static=True)
        recording.send_blueprint(calibration_blueprint())

    data, _ = record_in_memory(CALIBRATION_APPLICATION_ID, log, recording_id=CALIBRATION_APPLICATION_ID)
    parts.write(len(results), data)


def runs_markdown(results: list[RunResult]) -> str:
    """Every run's result as a Markdown table, with where the run starts in the recording."""
    lines = ["| at s | sub-action | arms | cell | run | WIP built by | result | s |",
             "|---:|---|---|---:|---:|---|---|---:|"]
    for index, result in enumerate(results):
        task = result.task
        failed = next((e for e in result.executions if not e.ok), None)
        verdict = "ok" if failed is None else f"{failed.cause}: {failed.detail}"
        lines.append(f"| {index * RECORDING_SLOT_SECONDS:.0f} | {task.sub_action} | {'+'.join(task.agents)} | "
                     f"{task.cell} | {task.run + 1} | {task.built_by} | {verdict.replace('|', '/')} | "
                     f"{result.sim_time:.2f} |")
    return "\n".join(lines)


def _start_worker(layout: Layout, agents: CellAgents, book: SkillBook, parts: RecordingParts | None) -> None:
    """Per process: one cell simulation for all its runs."""
    _worker.update(cell=CellSim(layout, agents), book=book, parts=parts)


def _run_indexed(index: int, task: RunTask, built: dict[SetupKey, CellState] | None) -> RunResult:
    """One run; with a recording directory, the run is recorded whole (its setup simulated anew) into
    a part file of its own."""
    cell, book, parts = _worker["cell"], _worker["book"], _worker["parts"]
    if parts is None:
        return run_task(cell, book, task, built)

    def record(stream: "object") -> RunResult:
        from cell.recorder import recording

        cell.reset()
        with recording(cell, stream, time_offset=index * RECORDING_SLOT_SECONDS) as recorder:
            recorder.annotate("runs", f"{task.sub_action} by {'+'.join(task.agents)}, cell {task.cell}, "
                                      f"run {task.run + 1}, from the WIP the {task.built_by} built", 0.0)
            result = run_task(cell, book, task)
        for execution in result.executions:
            recorder.annotate(f"agents/{execution.agent}", f"{execution.sub_action} {execution.verdict}",
                              execution.end if execution.end is not None else cell.data.time)
        return result

    data, result = record_in_memory(CALIBRATION_APPLICATION_ID, record, recording_id=CALIBRATION_APPLICATION_ID)
    parts.write(index, data)
    return result


def _run_group(group: list[tuple[int, RunTask]]) -> list[RunResult]:
    """The runs of one cell and run number in one process, each setup state built once among them."""
    built: dict[SetupKey, CellState] = {}
    return [_run_indexed(index, task, built) for index, task in group]


def run_groups(tasks: list[RunTask], jobs: int) -> list[list[int]]:
    """The tasks' indices, grouped by cell and run (the runs whose setups can be shared) and each
    group split into as many parts as keep `jobs` processes busy; in a part, the runs whose setups
    share their first steps come one after the other."""
    by_cell_run: dict[tuple[int, int], list[int]] = {}
    for index, task in enumerate(tasks):
        by_cell_run.setdefault((task.cell, task.run), []).append(index)
    parts = -(-jobs // max(len(by_cell_run), 1))
    groups = []
    for indices in by_cell_run.values():
        indices = sorted(indices, key=lambda index: tasks[index].setup)
        size = -(-len(indices) // parts)
        groups += [indices[start:start + size] for start in range(0, len(indices), size)]
    return groups


def run_calibration(layout: Layout, agents: CellAgents, book: SkillBook, tasks: list[RunTask], jobs: int,
                    parts: RecordingParts | None = None) -> tuple[list[RunResult], float]:
    """Every task, over `jobs` processes; returns the results (in task order) and the wall time."""
    started = time.perf_counter()
    groups = run_groups(tasks, jobs)
    done = parallel_map(_run_group, [[(index, tasks[index]) for index in group] for group in groups], jobs,
                        "calibrate", f"groups of runs ({len(tasks)} runs)", initializer=_start_worker,
                        initargs=(layout, agents, book, parts))
    results: list[RunResult | None] = [None] * len(tasks)
    for group, group_results in zip(groups, done):
        for index, result in zip(group, group_results):
            results[index] = result
    return results, time.perf_counter() - started


def reference_means(path: Path | None) -> dict[tuple[str, str], float]:
    """A product's reference durations (the shaker's: thesis table 5.1, RobotStudio's robot
    durations), to compare the simulated ones with; none where the product has no reference table."""
    return {} if path is None else {key: d.mean for key, d in read_durations(path).entries.items()}
