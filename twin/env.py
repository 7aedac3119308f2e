"""The digital twin's environment step (thesis §6.2 step 4) with the `dm_env` interface.

From the current WIP and an admissible action: the next WIP (deterministic) and a sampled reward,
minus the duration of the action, drawn from a seeded numpy Generator.
"""

import dm_env
import numpy as np
from dm_env import specs

from twin.durations import RewardModel
from twin.errors import InadmissibleActionError
from twin.mdp import AssemblyMDP


def check_admissible(mdp: AssemblyMDP, state: int, action: int) -> None:
    """Raise the twin's error where `action` may not be taken in `state` (the cell's env raises it too)."""
    if not 0 <= action < mdp.n_actions or mdp.successor[state, action] < 0:
        shown = mdp.action_label(action) if 0 <= action < mdp.n_actions else "unknown"
        raise InadmissibleActionError(f"action {action} {shown} is not admissible in state {state} "
                                      f"{mdp.state_labels[state]}")


class WipEnvironment(dm_env.Environment):
    """What the twin's and the cell's environments share: the MDP's WIP index as the observation,
    its action index as the action, and the current WIP."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, seed: int) -> None:
        self.mdp = mdp
        self.rewards = rewards
        self.rng = np.random.default_rng(seed)
        self._state: int | None = None
        self.last_durations: np.ndarray = np.zeros(len(mdp.sub_agents))

    @property
    def state(self) -> int:
        if self._state is None:
            raise InadmissibleActionError("the episode has not started: call reset() first")
        return self._state

    def admissible_actions(self) -> np.ndarray:
        """Indices of the actions admissible in the current state."""
        return self.mdp.admissible_actions(self.state)

    def observation_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(self.mdp.n_states, name="wip")

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(self.mdp.n_actions, name="action")


class AssemblyEnv(WipEnvironment):
    """Episodes run from the null WIP to the finished product; observations are state indices."""

    def reset(self) -> dm_env.TimeStep:
        self._state = self.mdp.initial_state
        return dm_env.restart(self._state)

    def step(self, action: int) -> dm_env.TimeStep:
        state = self.state
        if state == self.mdp.absorbing_state:
            # dm_env: a step after the LAST time step starts the next episode (the next product).
            return self.reset()
        check_admissible(self.mdp, state, action)
        self.last_durations = self.rewards.sample_durations(action, self.rng)
        reward = -float(self.last_durations.max())
        self._state = int(self.mdp.successor[state, action])
        if self._state == self.mdp.absorbing_state:
            return dm_env.termination(reward, self._state)
        return dm_env.transition(reward, self._state)
