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
"""

from collections import Counter
from typing import TYPE_CHECKING

import dm_env
import numpy as np

from cell.executor import Execution, Job, execute_jobs, execute_step
from cell.simulation import CellSim, CellState
from cell.subactions import SkillBook
from twin.durations import RewardModel, human_agents
from twin.env import WipEnvironment, check_admissible
from twin.mdp import AssemblyMDP

if TYPE_CHECKING:
    from twin.events import EventSchedule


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

    def begin(self) -> int:
        """The next product's number (its warehouse cells and box slot). Where the cell is recorded,
        episode k's poses go at `recording_start` + (k - 1) EPISODE_SLOT_S on the recording's time
        line (a restored cell's clock goes back)."""
        self.episodes += 1
        self.product = (self.episodes - 1) % self.capacity + 1
        if self.product == 1 and self.episodes > 1:
            self.cell.restore(self._full)  # refilled: every warehouse cell and box slot free again
        self._start = self.cell.save()
        if self.cell.recorder is not None:
            self.cell.recorder.time_offset = self.episode_start(self.episodes) - self.cell.data.time
        return self.product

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



class CellEventRunner:
    """Event-driven learning's episodes in the cell (scheduler/event_learning.py): a product built
    to an event-driven schedule, each entry started when those it waits for have ended, the human's
    parts lasting the durations drawn for them; returns each entry's sub-agents' executed durations
    (None for an entry that failed or never started: the product is then scrapped)."""

    def __init__(self, cell: CellSim, book: SkillBook, capacity: int, humans: set[str]) -> None:
        self.cell, self.book, self.humans = cell, book, humans
        self.products = CellProducts(cell, capacity)

    def __call__(self, schedule: "EventSchedule", drawn: list[dict[str, float]]) -> list[dict[str, float] | None]:
        product = self.products.begin()
        jobs = [Job(e.sub_action, e.agents, e.after,
                    human_seconds=next((drawn[k][a] for a in e.agents if a in self.humans), None))
                for k, e in enumerate(schedule.entries)]
        started = self.cell.data.time
        executions = execute_jobs(self.cell, self.book, jobs, product)
        self.products.sim_time += max((e.end for job in executions for e in job if e.end is not None),
                                      default=started) - started
        failed = [e for job in executions for e in job if not e.ok]
        if failed:
            self.products.scrap(failed)
        return [None if not job or any(not e.ok for e in job) else {e.agent: e.duration for e in job}
                for job in executions]
