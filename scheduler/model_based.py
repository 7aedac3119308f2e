"""A sample-efficient learner: a model of the durations, not of the state-action values.

An action's duration is the longest of its sub-actions', and a sub-action's duration depends only on
who does it: the shaker's 329 state-action pairs share a few tens of (sub-agent, sub-action)
distributions, and every step shows the duration of each of its sub-actions (the environment's
`last_durations`, as a real cell timestamps each one). The learner estimates every distribution from
every observation and plans on the estimates with policy iteration, optimistic where it is unsure:
a pair never tried takes no time, a tried one its mean less `confidence` standard errors (a lower
confidence bound on a duration). The spread behind that error counts a prior spread as one
observation's worth (the scaled-inverse-χ² prior with one degree of freedom), so that two or three
close draws of a noisy duration do not make the learner sure of a mean it has barely seen. It acts
greedily on that plan, so it tries what might be faster until the data says it is not, and replans
after every step.
"""

import numpy as np

from scheduler.policy_iteration import GAMMA, policy_iteration
from twin.durations import RewardModel
from twin.mdp import AssemblyMDP

# Standard errors below the mean that a duration may still be (optimism), and the prior spread of
# every pair, weighed as one observation: about a human's at high variance (1 s²). A pair seen once
# has it as its spread; the data outweighs it as the observations grow.
DEFAULT_CONFIDENCE = 1.0
PRIOR_STD_S = 1.0


class DurationEstimates:
    """Per (sub-agent, sub-action): how often its duration was seen, its mean and spread, and the
    optimistic bound a learner plans on."""

    def __init__(self, mdp: AssemblyMDP, confidence: float = DEFAULT_CONFIDENCE) -> None:
        self.mdp, self.confidence = mdp, confidence
        shape = (len(mdp.sub_agents), len(mdp.sub_actions))
        self.count = np.zeros(shape)
        self.mean = np.zeros(shape)
        # Welford's sum of squared deviations, started at the prior's one observation of spread.
        self._squares = np.full(shape, PRIOR_STD_S ** 2)

    def start_from(self, prior: RewardModel, weight: float) -> None:
        """Take a durations table (the twin's, say the calibrated one) as `weight` observations of
        each (sub-agent, sub-action) it has, at its mean and variance (its variance replacing the
        prior spread): learning then refines what the twin knows instead of starting from nothing."""
        index = {name: k for k, name in enumerate(self.mdp.sub_actions)}
        for (name, agent), (mean, std) in prior.per_sub_action(self.mdp).items():
            pair = (self.mdp.sub_agents.index(agent), index[name])
            self.count[pair], self.mean[pair] = weight, mean
            self._squares[pair] = std ** 2 * weight

    def observe(self, agent: int, sub_action: int, duration: float) -> None:
        self.count[agent, sub_action] += 1
        delta = duration - self.mean[agent, sub_action]
        self.mean[agent, sub_action] += delta / self.count[agent, sub_action]
        self._squares[agent, sub_action] += delta * (duration - self.mean[agent, sub_action])

    def optimistic(self) -> np.ndarray:
        """[sub-agent, sub-action] lower confidence bounds (0 where never seen; Wait, index 0, is 0)."""
        seen = self.count > 0
        # The prior's degree of freedom beside the count's n − 1: the squares over n.
        variance = self._squares / np.maximum(self.count, 1)
        bound = self.mean - self.confidence * np.sqrt(variance / np.maximum(self.count, 1))
        return np.where(seen, np.maximum(bound, 0.0), 0.0)

    def as_rewards(self, durations: np.ndarray) -> RewardModel:
        """A reward model whose actions last what `durations` [sub-agent, sub-action] says, exactly."""
        means = durations[np.arange(len(self.mdp.sub_agents)), self.mdp.action_table]
        return RewardModel(mean=means, std=np.zeros_like(means))


class ModelBasedLearner:
    """Duration estimates per (sub-agent, sub-action) and the optimistic plan on them."""

    def __init__(self, mdp: AssemblyMDP, confidence: float = DEFAULT_CONFIDENCE, gamma: float = GAMMA) -> None:
        self.mdp, self.gamma = mdp, gamma
        self.estimates = DurationEstimates(mdp, confidence)
        self._replan()

    @property
    def count(self) -> np.ndarray:
        return self.estimates.count

    @property
    def mean(self) -> np.ndarray:
        return self.estimates.mean

    def start_from(self, prior: RewardModel, weight: float) -> None:
        self.estimates.start_from(prior, weight)
        self._replan()

    def optimistic_durations(self) -> np.ndarray:
        return self.estimates.optimistic()

    def _replan(self) -> None:
        self.q = policy_iteration(self.mdp, self.estimates.as_rewards(self.optimistic_durations()).expected_reward,
                                  self.gamma).q_values

    def begin_episode(self, episode: int) -> None:
        """Nothing changes per episode: the plan follows the data."""

    def act(self, state: int) -> int:
        return int(np.argmax(self.q[state]))

    def observe(self, action: int, durations: np.ndarray) -> None:
        """The sampled duration of each sub-agent's sub-action in one step (Wait excluded)."""
        for agent, sub_action in enumerate(self.mdp.action_table[action]):
            if sub_action:
                self.estimates.observe(agent, sub_action, durations[agent])

    def learn(self, state: int, action: int, reward: float, next_state: int) -> None:
        """The reward adds nothing the durations did not say: replan on the new estimates."""
        self._replan()
