"""The model-based learner (scheduler/model_based.py): it learns each (sub-agent, sub-action)
duration from the durations every step shows, plans optimistically, and reaches the optimal policy
of the full shaker MDP in tens of episodes."""

from pathlib import Path

import numpy as np
import pytest

from scheduler.cli import main
from scheduler.experiments import TrainingConfig, median_episodes, train_seeds
from scheduler.model_based import PRIOR_STD_S, DurationEstimates, ModelBasedLearner
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import greedy_path
from twin.durations import read_durations, reward_model
from twin.mdp import AssemblyMDP, compile_workflow

ASSETS = Path(__file__).resolve().parents[1] / "assets"
SHAKER = ASSETS / "products" / "shaker" / "workflow.drawio"
THESIS = ASSETS / "products" / "shaker" / "reference.toml"


@pytest.fixture(scope="module")
def mdp() -> AssemblyMDP:
    return compile_workflow(SHAKER)


def test_each_observed_sub_action_updates_its_own_estimate_only(mdp: AssemblyMDP) -> None:
    learner = ModelBasedLearner(mdp)
    action = int(mdp.admissible_actions(mdp.initial_state)[0])
    busy = [k for k, i in enumerate(mdp.action_table[action]) if i]
    for seconds in (2.0, 4.0):
        learner.observe(action, np.full(len(mdp.sub_agents), seconds))
    for agent in busy:
        sub_action = mdp.action_table[action][agent]
        assert learner.count[agent, sub_action] == 2 and learner.mean[agent, sub_action] == pytest.approx(3.0)
    assert learner.count.sum() == 2 * len(busy)
    # Optimism: a pair never tried takes no time; a tried one its mean less a standard error, of a
    # spread that counts the prior's as one observation beside the sample's squares (2 s² here).
    bounds = learner.optimistic_durations()
    agent = busy[0]
    sub_action = mdp.action_table[action][agent]
    assert bounds[agent, sub_action] == pytest.approx(3.0 - np.sqrt((PRIOR_STD_S ** 2 + 2.0) / 2 / 2))
    untried = learner.count == 0
    assert np.all(bounds[untried] == 0.0)


def test_two_equal_draws_do_not_make_it_sure_of_a_mean_it_has_barely_seen(mdp: AssemblyMDP) -> None:
    """Two draws alike (a noisy duration seen twice, both high) have no sample spread: the bound
    keeps the prior's, so the pair is tried again where a rival is that much quicker."""
    estimates = DurationEstimates(mdp)
    for _ in range(2):
        estimates.observe(1, 1, 11.0)
    assert estimates.optimistic()[1, 1] == pytest.approx(11.0 - PRIOR_STD_S / 2)
    for _ in range(398):  # the data outweighs the prior as it grows
        estimates.observe(1, 1, 11.0)
    assert estimates.optimistic()[1, 1] == pytest.approx(11.0, abs=0.01)


def test_it_plans_the_optimum_once_it_knows_every_duration(mdp: AssemblyMDP) -> None:
    rewards = reward_model(mdp, read_durations(THESIS), 0.0)
    learner = ModelBasedLearner(mdp)
    for action in range(mdp.n_actions):
        for _ in range(2):
            learner.observe(action, rewards.mean[action])
    learner.learn(0, 0, 0.0, 0)
    assert greedy_path(mdp, learner.q) == reference_optimum(mdp, rewards).path


@pytest.mark.parametrize(("variance", "goal"), [(0.25, 30), (1.0, 60)])
def test_every_seed_reaches_the_optimal_policy_in_tens_of_episodes(mdp: AssemblyMDP, variance: float,
                                                                    goal: int) -> None:
    """The goal of 10 seeds on the full MDP: all converge, the median within 30 episodes at low
    human variance and 60 at high."""
    rewards = reward_model(mdp, read_durations(THESIS), variance)
    optimum = reference_optimum(mdp, rewards).cycle_time
    results = train_seeds(mdp, rewards, TrainingConfig("model-based", 200), list(range(10)), optimum, jobs=2)
    assert all(r.final_optimal and r.episodes_to_optimal is not None for r in results)
    assert median_episodes(results) <= goal


def test_train_takes_the_model_based_learner(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", str(SHAKER), "--durations", str(THESIS), "--algorithm", "model-based",
                 "--seeds", "2", "--episodes", "60", "--json"]) == 0
    import json

    result = json.loads(capsys.readouterr().out)
    assert result["algorithm"] == "model-based" and result["episodes"] == 60
    assert len(result["episodes_to_optimal"]) == 2
