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

import dm_env
import numpy as np

from cell.executor import execute_step
from cell.simulation import CellSim, CellState
from cell.subactions import SkillBook
from twin.durations import RewardModel, human_agents
from twin.env import WipEnvironment, check_admissible
from twin.mdp import AssemblyMDP


class CellEnv(WipEnvironment):
    """Episodes run from the null WIP to the product in the box, in the physics cell `cell`."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, cell: CellSim, book: SkillBook,
                 capacity: int, failure_cost: float, seed: int) -> None:
        super().__init__(mdp, rewards, seed)
        self.cell, self.book = cell, book
        self.capacity, self.failure_cost = capacity, failure_cost
        self._humans = [k for k, agent in enumerate(mdp.sub_agents) if agent in human_agents(mdp)]
        cell.reset()
        self._full: CellState = cell.save()
        self._product_start: CellState | None = None
        self.episodes = 0
        self.product = 0
        self.sim_time = 0.0  # executed cell time over every step
        self.failures: Counter[tuple[str, str]] = Counter()
        self.failure_details: list[str] = []

    def reset(self) -> dm_env.TimeStep:
        self.episodes += 1
        self.product = (self.episodes - 1) % self.capacity + 1
        if self.product == 1 and self.episodes > 1:
            self.cell.restore(self._full)  # refilled: every warehouse cell and box slot free again
        self._product_start = self.cell.save()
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
        self.sim_time += float(durations.max())
        failed = [e for e in executions.values() if not e.ok]
        if failed:
            for execution in failed:
                self.failures[execution.agent, execution.sub_action] += 1
                self.failure_details.append(f"product {self.product}: {execution.agent} {execution.sub_action}: "
                                            f"{execution.cause}: {execution.detail}")
                durations[self.mdp.sub_agents.index(execution.agent)] += self.failure_cost
            self.last_durations = durations
            self.cell.restore(self._product_start)  # the scrap cleared away
            self._state = self.mdp.absorbing_state
            return dm_env.termination(-float(durations.max()), self._state)
        self.last_durations = durations
        self._state = int(self.mdp.successor[state, action])
        if self._state == self.mdp.absorbing_state:
            return dm_env.termination(-float(durations.max()), self._state)
        return dm_env.transition(-float(durations.max()), self._state)

