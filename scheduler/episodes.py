"""The one episode loop every learner runs on the twin's environment (thesis §6.2 step 4), and
what it records per episode for the metrics of §5.2."""

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from scheduler.metrics import WaitSplit
from scheduler.schedule import expected_cycle_time, greedy_path
from twin.env import AssemblyEnv


class Learner(Protocol):
    """A tabular learner: Q is [S, A] with -inf on the pairs it may not choose."""

    q: np.ndarray

    def begin_episode(self, episode: int) -> None:
        """Set the per-episode parameters (episode counts from 0)."""

    def act(self, state: int) -> int:
        """The action to take in `state`, among its admissible ones."""

    def learn(self, state: int, action: int, reward: float, next_state: int) -> None:
        """Use one sample ⟨s, a, r, s'⟩."""


@dataclass(frozen=True)
class LearningTrace:
    """Per-episode records of one learning run.

    `greedy_cycle_times[k]` is the expected cycle time of the greedy path after k episodes
    (index 0: before learning), the policy π_{k+1} of eq. 5.9.
    """

    total_rewards: np.ndarray
    human_waits: np.ndarray
    robot_waits: np.ndarray
    greedy_cycle_times: np.ndarray
    final_path: list[int]

    @property
    def cycle_times(self) -> np.ndarray:
        """The sampled duration of each episode's product (minus its total reward)."""
        return -self.total_rewards


def run_episodes(learner: Learner, env: AssemblyEnv, episodes: int) -> LearningTrace:
    """Algorithms 1 and 2's outer loop: `episodes` episodes from the null WIP to the product."""
    mdp, rewards = env.mdp, env.rewards
    split = WaitSplit.of(mdp)
    total_rewards = np.zeros(episodes)
    human_waits = np.zeros(episodes)
    robot_waits = np.zeros(episodes)
    greedy_cycle_times = np.zeros(episodes + 1)
    greedy_cycle_times[0] = expected_cycle_time(greedy_path(mdp, learner.q), rewards)
    # A learner that models durations sees each sub-action's sampled duration (env.last_durations).
    observe = getattr(learner, "observe", None)
    for episode in range(episodes):
        learner.begin_episode(episode)
        timestep = env.reset()
        state = timestep.observation
        step_durations = []
        total = 0.0
        while not timestep.last():
            action = learner.act(state)
            timestep = env.step(action)
            if observe is not None:
                observe(action, env.last_durations)
            learner.learn(state, action, timestep.reward, timestep.observation)
            step_durations.append(env.last_durations)
            total += timestep.reward
            state = timestep.observation
        human_wait, robot_wait = split.wait_times(np.array(step_durations))
        total_rewards[episode] = total
        human_waits[episode] = human_wait.sum()
        robot_waits[episode] = robot_wait.sum()
        greedy_cycle_times[episode + 1] = expected_cycle_time(greedy_path(mdp, learner.q), rewards)
    return LearningTrace(total_rewards=total_rewards, human_waits=human_waits,
                         robot_waits=robot_waits, greedy_cycle_times=greedy_cycle_times,
                         final_path=greedy_path(mdp, learner.q))
