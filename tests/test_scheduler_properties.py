"""Property tests on generated layered workflows (tests/strategies.py): policy iteration equals an
exhaustive search over paths, and both learners with enough episodes find the same cycle time."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scheduler.experiments import TrainingConfig, train_seed
from scheduler.policy_iteration import GAMMA, reference_optimum
from scheduler.schedule import expected_cycle_time
from scheduler_workflows import compile_shape, durations_for
from strategies import layered_shapes

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
MEANS = st.lists(st.integers(1, 9), min_size=64, max_size=64)


def _all_paths(mdp, state=None):
    """Every action sequence from `state` (the initial one by default) to the absorbing state."""
    state = mdp.initial_state if state is None else state
    if state == mdp.absorbing_state:
        yield []
        return
    for action in mdp.admissible_actions(state):
        for rest in _all_paths(mdp, int(mdp.successor[state, action])):
            yield [int(action), *rest]


def _discounted(path, rewards):
    return float(sum(GAMMA ** t * rewards.expected_reward[a] for t, a in enumerate(path)))


def _compiled(shape, means, tmp_path, var):
    mdp = compile_shape(shape, tmp_path)
    names = sorted({(mdp.sub_actions[i], agent) for row in mdp.action_table
                    for i, agent in zip(row, mdp.sub_agents) if i})
    lookup = {key: float(means[n % len(means)]) for n, key in enumerate(names)}
    return mdp, durations_for(mdp, tmp_path, lambda name, agent: lookup[(name, agent)], var)


@SETTINGS
@given(shape=layered_shapes(max_branches=2), means=MEANS)
def test_policy_iteration_equals_exhaustive_search(shape, means, tmp_path):
    mdp, rewards = _compiled(shape, means, tmp_path, var=0.0)
    optimum = reference_optimum(mdp, rewards)
    paths = list(_all_paths(mdp))
    best = max(_discounted(path, rewards) for path in paths)
    assert optimum.solution.values[mdp.initial_state] == pytest.approx(best, abs=1e-9)
    assert _discounted(optimum.path, rewards) == pytest.approx(best, abs=1e-9)
    assert optimum.cycle_time == pytest.approx(expected_cycle_time(optimum.path, rewards))
    # The shortest cycle over all paths is never longer than the discounted optimum's.
    assert min(expected_cycle_time(path, rewards) for path in paths) <= optimum.cycle_time + 1e-9


@SETTINGS
@given(shape=layered_shapes(max_branches=2), means=MEANS, seed=st.integers(0, 2**16))
def test_learners_find_the_optimal_cycle_time(shape, means, seed, tmp_path):
    mdp, rewards = _compiled(shape, means, tmp_path, var=0.0)
    optimum = reference_optimum(mdp, rewards)
    for config in (TrainingConfig("q-learning", 400, strategy="B-C", averaged_reward=True),
                   TrainingConfig("delayed-q", 400, m=1, eps1=0.01)):
        result = train_seed(mdp, rewards, config, seed, optimum.cycle_time)
        assert result.final_cycle_time == pytest.approx(optimum.cycle_time, abs=1e-9), config
        assert np.isfinite(result.trace.total_rewards).all()
