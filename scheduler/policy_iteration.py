"""Policy iteration (thesis chapter 7, algorithm 13) on the expected-duration MDP: the reference optimum.

The compiled MDP is a deterministic stochastic-shortest-path problem: T(s'|s, a) is 1 for
s' = successor[s, a]; R(s, a) is minus the expected duration of a (thesis §4.4). Evaluation is the
linear solve of algorithm 13 row 8, (I − γ T^π) V = R^π, over the non-absorbing states (the absorbing
state has value 0); improvement (rows 9–11) looks at the admissible actions only. Ties between
actions of equal Q are broken towards the lowest action index, so the policy is deterministic: during
the iterations the current action is kept unless another is strictly better (beyond `tolerance`), so
the loop stops; the returned policy takes, in each state, the lowest-index action of maximal Q.
"""

from dataclasses import dataclass

import numpy as np

from scheduler.schedule import expected_cycle_time, greedy_path
from twin.durations import RewardModel
from twin.mdp import AssemblyMDP

GAMMA = 0.99  # thesis §4.4: far-sighted


@dataclass(frozen=True)
class PolicyIterationResult:
    """The optimal deterministic policy (-1 at the absorbing state), its values and Q-values."""

    policy: np.ndarray
    values: np.ndarray
    q_values: np.ndarray  # [S, A], -inf where inadmissible
    iterations: int


def q_from_values(mdp: AssemblyMDP, action_rewards: np.ndarray, values: np.ndarray,
                  gamma: float) -> np.ndarray:
    """Q(s, a) = R(a) + γ V(successor[s, a]) for admissible pairs, -inf elsewhere (rows 9–10)."""
    admissible = mdp.admissible
    nxt = np.where(admissible, mdp.successor, 0)
    q = action_rewards[np.newaxis, :] + gamma * values[nxt]
    return np.where(admissible, q, -np.inf)


def policy_iteration(mdp: AssemblyMDP, action_rewards: np.ndarray, gamma: float = GAMMA,
                     tolerance: float = 1e-12) -> PolicyIterationResult:
    """Algorithm 13 with exact evaluation; `action_rewards[a]` is R(s, a) (state independent here)."""
    n_states = mdp.n_states
    live = np.flatnonzero(mdp.admissible.any(axis=1))  # every state but the absorbing one
    admissible = mdp.admissible
    # Arbitrary initial policy (row 2): the lowest admissible action of each state.
    policy = np.where(admissible.any(axis=1), admissible.argmax(axis=1), -1)
    position = np.full(n_states, -1)
    position[live] = np.arange(live.size)
    iterations = 0
    while True:
        iterations += 1
        # Policy evaluation (rows 6–8) on the live states; V(absorbing) = 0.
        chosen = policy[live]
        nxt = mdp.successor[live, chosen]
        transition = np.zeros((live.size, live.size))
        into_live = position[nxt] >= 0
        transition[np.flatnonzero(into_live), position[nxt[into_live]]] = 1.0
        values = np.zeros(n_states)
        values[live] = np.linalg.solve(np.eye(live.size) - gamma * transition, action_rewards[chosen])
        # Policy improvement (rows 9–11), over admissible actions, lowest index on ties.
        q = q_from_values(mdp, action_rewards, values, gamma)
        best = q[live].argmax(axis=1)
        current = q[live, chosen]
        improve = q[live, best] > current + tolerance
        if not improve.any():
            best_value = q[live].max(axis=1, keepdims=True)
            policy[live] = (q[live] >= best_value - tolerance).argmax(axis=1)
            return PolicyIterationResult(policy=policy, values=values, q_values=q,
                                         iterations=iterations)
        policy[live[improve]] = best[improve]


@dataclass(frozen=True)
class Optimum:
    """The reference optimum of an MDP at expected durations: the greedy path of policy iteration."""

    path: list[int]
    cycle_time: float
    solution: PolicyIterationResult


def reference_optimum(mdp: AssemblyMDP, rewards: RewardModel, gamma: float = GAMMA) -> Optimum:
    """Policy iteration on the expected rewards and its greedy path from the initial state."""
    solution = policy_iteration(mdp, rewards.expected_reward, gamma)
    path = greedy_path(mdp, solution.q_values)
    return Optimum(path=path, cycle_time=expected_cycle_time(path, rewards), solution=solution)
