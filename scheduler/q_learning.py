"""Q-learning (thesis §5.1.1, algorithm 1) with the normal or the averaged reward (eq. 5.5–5.6).

Q starts at 0 (row 3); the behaviour is ε-greedy over the admissible actions of the state (row 12,
eq. 5.4: with probability ε a uniformly random admissible action, else the greedy one, lowest index
on ties); α and ε follow a §5.2.1.1 strategy over the learning phase.
"""

import numpy as np

from scheduler.policy_iteration import GAMMA
from scheduler.strategies import alpha_schedule, epsilon_schedule, parse_strategy
from twin.mdp import AssemblyMDP


class QLearner:
    """Algorithm 1 for a learning phase of `episodes` episodes."""

    def __init__(self, mdp: AssemblyMDP, episodes: int, rng: np.random.Generator,
                 strategy: str = "B-C", averaged_reward: bool = True, gamma: float = GAMMA) -> None:
        alpha_trend, epsilon_trend = parse_strategy(strategy)
        self.alphas = alpha_schedule(alpha_trend, episodes)
        self.epsilons = epsilon_schedule(epsilon_trend, episodes)
        self.averaged_reward = averaged_reward
        self.gamma = gamma
        self.rng = rng
        self.absorbing_state = mdp.absorbing_state
        self.admissible = [mdp.admissible_actions(s).tolist() for s in range(mdp.n_states)]
        self.q = np.where(mdp.admissible, 0.0, -np.inf)
        self.average = np.zeros(mdp.successor.shape)  # R^avg (row 4)
        self.visits = np.zeros(mdp.successor.shape, dtype=np.int64)  # Num (row 5)
        self.alpha = 0.0
        self.epsilon = 0.0

    def begin_episode(self, episode: int) -> None:
        self.alpha = float(self.alphas[episode])
        self.epsilon = float(self.epsilons[episode])

    def act(self, state: int) -> int:
        if self.rng.random() < self.epsilon:
            choices = self.admissible[state]
            return choices[int(self.rng.random() * len(choices))]
        return int(self.q[state].argmax())

    def learn(self, state: int, action: int, reward: float, next_state: int) -> None:
        if self.averaged_reward:  # rows 14–15, eq. 5.5
            visits = self.visits[state, action]
            reward = (visits * self.average[state, action] + reward) / (visits + 1)
            self.average[state, action] = reward
            self.visits[state, action] = visits + 1
        future = 0.0 if next_state == self.absorbing_state else self.q[next_state].max()
        q = self.q[state, action]
        self.q[state, action] = q + self.alpha * (reward + self.gamma * future - q)  # row 16
