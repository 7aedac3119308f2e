"""The physics cell as the twin's environment (issue 19): the same `dm_env` interface, observations
and actions as twin/env.py's AssemblyEnv, but a step executes the action's sub-actions in the cell
(the arms in physics, the human kinematically for a duration drawn from its table) from the WIP the
episode has built so far, and the reward is minus the executed step's time.

An episode is one product: episode k takes warehouse cells ((k - 1) mod C) + 1 and box slot the same;
when all C are used the cell is refilled (restored to its state before the first product, as an
operator refills the warehouses and empties the box).

A failed sub-action scraps the product: the episode ends and the cell goes back to how it was
before that product began (the scrap cleared away), the next product taking the next cells. The
failed step's reward is minus its time and minus the optimal cycle time of the twin (the product has
to be built again, from nothing, in at best that long): an action that fails then costs what a
failure costs the factory, and a learner weighs it against the time it would save. The sub-agent
whose sub-action failed is reported that cost as its duration (`last_durations`), so that a learner
of durations learns it the same way. Failures are counted per (sub-agent, sub-action).

CellEventEnv is the same cell as the event-driven semi-MDP of twin/event_env.py: a decision whenever
a sub-action ends, the cell's executor (cell/executor.py job_events) starting the decided sub-actions
in the control tick it is taken in.
"""

import time
from collections import Counter
from collections.abc import Generator

import dm_env
import numpy as np

from cell.executor import Execution, Job, execute_step, job_events
from cell.simulation import CellSim, CellState
from cell.subactions import SkillBook
from twin.durations import RewardModel, human_agents
from twin.env import WipEnvironment, check_admissible
from twin.event_env import Ended, EventEnvironment
from twin.mdp import AssemblyMDP, Option


# Simulated seconds between two episodes' starts in a recording of them: longer than a product takes
# (the shaker's 37-90 s, a sub-action's timeout included).
EPISODE_SLOT_S = 300.0


class CellProducts:
    """The cell's products one after the other: product k of warehouse cells ((k - 1) mod C) + 1,
    the cell refilled when all C are used, a scrapped product's cell restored to before it began;
    the cell time of what ran and the failures per (sub-agent, sub-action)."""

    def __init__(self, cell: CellSim, capacity: int) -> None:
        self.cell, self.capacity = cell, capacity
        # Where a recording of the cell (cell.recorder) puts the first episode.
        self.recording_start = cell.recorder.time_offset if cell.recorder is not None else 0.0
        cell.reset()
        self._full: CellState = cell.save()
        self._start: CellState | None = None
        self.episodes = 0
        self.product = 0
        self.sim_time = 0.0
        self.failures: Counter[tuple[str, str]] = Counter()
        self._begun: list[tuple[float, float]] = []  # (cell time, wall clock) as each episode began

    def begin(self) -> int:
        """The next product's number (its warehouse cells and box slot). Where the cell is recorded,
        episode k's poses go at `recording_start` + (k - 1) EPISODE_SLOT_S on the recording's time
        line (a restored cell's clock goes back)."""
        self.episodes += 1
        self._begun.append((self.sim_time, time.perf_counter()))
        self.product = (self.episodes - 1) % self.capacity + 1
        if self.product == 1 and self.episodes > 1:
            self.cell.restore(self._full)  # refilled: every warehouse cell and box slot free again
        self._start = self.cell.save()
        if self.cell.recorder is not None:
            self.cell.recorder.time_offset = self.episode_start(self.episodes) - self.cell.data.time
        return self.product

    def time_through(self, episodes: int) -> tuple[float, float]:
        """Cell time and wall time (s) from the first episode's start to the end of episode
        `episodes` (the next one's start, or now for the last so far): the learning's between them included."""
        ends = [*self._begun[1:], (self.sim_time, time.perf_counter())]
        cell_time, wall = ends[episodes - 1]
        return cell_time, wall - self._begun[0][1]

    def episode_start(self, episode: int) -> float:
        """Where episode `episode` (1-based) starts in a recording of the cell."""
        return self.recording_start + (episode - 1) * EPISODE_SLOT_S

    def scrap(self, failed: list[Execution]) -> None:
        """The product is scrapped for `failed`: counted, and the cell cleared of it."""
        for execution in failed:
            self.failures[execution.agent, execution.sub_action] += 1
        self.cell.restore(self._start)


class CellEnv(WipEnvironment):
    """Episodes run from the null WIP to the product in the box, in the physics cell `cell`."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, cell: CellSim, book: SkillBook,
                 capacity: int, failure_cost: float, seed: int) -> None:
        super().__init__(mdp, rewards, seed)
        self.cell, self.book, self.failure_cost = cell, book, failure_cost
        self.products = CellProducts(cell, capacity)
        self._humans = [k for k, agent in enumerate(mdp.sub_agents) if agent in human_agents(mdp)]

    @property
    def product(self) -> int:
        return self.products.product

    @property
    def episodes(self) -> int:
        return self.products.episodes

    @property
    def sim_time(self) -> float:
        return self.products.sim_time

    @property
    def failures(self) -> Counter[tuple[str, str]]:
        return self.products.failures

    def reset(self) -> dm_env.TimeStep:
        self.products.begin()
        self._state = self.mdp.initial_state
        return dm_env.restart(self._state)

    def step(self, action: int) -> dm_env.TimeStep:
        state = self.state
        if state == self.mdp.absorbing_state:
            return self.reset()  # dm_env: a step after the LAST time step starts the next episode
        check_admissible(self.mdp, state, action)
        drawn = self.rewards.sample_durations(action, self.rng)
        assignment = {self.mdp.sub_agents[k]: self.mdp.sub_actions[index]
                      for k, index in enumerate(self.mdp.action_table[action]) if index}
        humans = {self.mdp.sub_agents[k]: float(drawn[k]) for k in self._humans if self.mdp.action_table[action, k]}
        executions = {e.agent: e for e in execute_step(self.cell, self.book, assignment, self.product, humans)}
        durations = np.array([executions[agent].duration or 0.0 if agent in executions else 0.0
                              for agent in self.mdp.sub_agents])
        self.products.sim_time += float(durations.max())
        failed = [e for e in executions.values() if not e.ok]
        if failed:
            for execution in failed:
                durations[self.mdp.sub_agents.index(execution.agent)] += self.failure_cost
            self.last_durations = durations
            self.products.scrap(failed)
            self._state = self.mdp.absorbing_state
            return dm_env.termination(-float(durations.max()), self._state)
        self.last_durations = durations
        self._state = int(self.mdp.successor[state, action])
        if self._state == self.mdp.absorbing_state:
            return dm_env.termination(-float(durations.max()), self._state)
        return dm_env.transition(-float(durations.max()), self._state)



class CellEventEnv(EventEnvironment):
    """The event-driven semi-MDP (twin/event_env.py) in the physics cell: a decision's sub-actions
    start in the control tick it is taken in (a sub-agent freed in a tick may start its next one in
    it), the arms in physics and the human kinematically for a duration drawn from its table, and a
    step runs the cell until one ends. A failure scraps the product as CellEnv does, and costs as much:
    its sub-agents are reported their time plus the failure cost."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, cell: CellSim, book: SkillBook,
                 capacity: int, failure_cost: float, seed: int) -> None:
        super().__init__(mdp, rewards, seed, failure_cost)
        self.cell, self.book = cell, book
        self.products = CellProducts(cell, capacity)
        self._humans = set(human_agents(mdp))

    def _begin(self) -> None:
        self._product = self.products.begin()
        self._events: Generator[set[int], list[Job] | None, list[list[Execution]]] | None = None
        self._options: list[Option] = []  # job index → its sub-action
        self._executions: dict[int, list[Execution]] = {}  # job index → its executions, once started
        self._new: list[Job] = []

    def _start(self, decision: tuple[Option, ...]) -> None:
        for option in decision:
            humans = tuple(a for a in option.group if a in self._humans)
            seconds = self.draw(option, humans)[humans[0]] if humans else None
            self._new.append(Job(option.panel.name, option.group, human_seconds=seconds))
            self._options.append(option)

    def _run_to_next_end(self) -> tuple[list[Ended], float]:
        began = self.cell.data.time
        jobs, self._new = self._new, []
        if self._events is None:
            self._events = job_events(self.cell, self.book, jobs, self._product,
                                      on_start=self._executions.__setitem__)
            ended = next(self._events)
        else:
            ended = self._events.send(jobs)
        elapsed = self.cell.data.time - began
        self.products.sim_time += elapsed
        return [self._ended(index) for index in sorted(ended)], elapsed

    def _ended(self, index: int) -> Ended:
        executions = self._executions[index]
        ok = all(e.ok for e in executions)
        return Ended(self._options[index], {e.agent: e.duration + (0.0 if e.ok else self.failure_cost)
                                            for e in executions}, ok)

    def _scrap(self) -> None:
        self._events.close()  # what still runs stops where it is
        self.products.scrap([e for job in self._executions.values() for e in job if e.end is not None and not e.ok])
