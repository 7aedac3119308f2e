"""Delayed Q-learning (thesis §5.1.2, algorithm 2; Strehl et al.).

Q starts at 1/(1−γ), "optimism in the face of uncertainty", and the behaviour is greedy over the
admissible actions (row 16, lowest index on ties). A pair's Q changes only after m samples, to their
average plus ε1, and only when that lowers it by at least 2·ε1 (rows 18–34, eq. 5.7–5.8); the LEARN
flags stop attempted updates until some Q-value changes again.
"""

import numpy as np

from scheduler.policy_iteration import GAMMA
from twin.mdp import AssemblyMDP


class DelayedQLearner:
    """Algorithm 2 with parameters m and ε1; it needs no randomness of its own."""

    def __init__(self, mdp: AssemblyMDP, m: int = 1, eps1: float = 1.0, gamma: float = GAMMA) -> None:
        self.m = m
        self.eps1 = eps1
        self.gamma = gamma
        self.absorbing_state = mdp.absorbing_state
        shape = mdp.successor.shape
        self.q = np.where(mdp.admissible, 1.0 / (1.0 - gamma), -np.inf)  # row 3
        self.update_sum = np.zeros(shape)  # U (row 4)
        self.samples = np.zeros(shape, dtype=np.int64)  # l (row 5)
        self.attempted_at = np.zeros(shape, dtype=np.int64)  # t(s, a) (row 6)
        self.learn_flag = np.ones(shape, dtype=bool)  # LEARN (row 7)
        self.last_change = 0  # t* (row 9)
        self.time = 0  # t (row 10)

    def begin_episode(self, episode: int) -> None:
        """Nothing changes between episodes: the exploration is driven by m and ε1 alone."""

    def act(self, state: int) -> int:
        return int(self.q[state].argmax())

    def learn(self, state: int, action: int, reward: float, next_state: int) -> None:
        pair = (state, action)
        if self.learn_flag[pair]:  # row 18
            future = 0.0 if next_state == self.absorbing_state else self.q[next_state].max()
            self.update_sum[pair] += reward + self.gamma * future  # row 19, eq. 5.8
            self.samples[pair] += 1
            if self.samples[pair] == self.m:  # row 21: attempted update
                target = self.update_sum[pair] / self.m
                if self.q[pair] - target >= 2.0 * self.eps1:  # row 22
                    self.q[pair] = target + self.eps1  # row 23, eq. 5.7
                    self.last_change = self.time
                elif self.attempted_at[pair] >= self.last_change:  # row 25
                    self.learn_flag[pair] = False
                self.attempted_at[pair] = self.time  # rows 28–30
                self.update_sum[pair] = 0.0
                self.samples[pair] = 0
        elif self.attempted_at[pair] < self.last_change:  # rows 32–33
            self.learn_flag[pair] = True
        self.time += 1  # row 36
