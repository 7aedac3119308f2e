"""Q-learning, Delayed Q-learning and the episode loop on a small compiled workflow."""

import errno
import multiprocessing
import os
import zlib
from types import SimpleNamespace

import numpy as np
import pytest

from scheduler.delayed_q import DelayedQLearner
from scheduler.episodes import run_episodes
from scheduler.experiments import TrainingConfig, median_episodes, train_seed, train_seeds
from scheduler.metrics import (WaitSplit, episodes_to_optimal, learning_phase_time, moving_average,
                               regret)
from scheduler.policy_iteration import reference_optimum
from scheduler.q_learning import QLearner
from scheduler.strategies import STRATEGIES, alpha_schedule, epsilon_schedule
from scheduler_workflows import SMALL_SHAPE, compile_shape, durations_for
from twin.env import AssemblyEnv
from twin.errors import YumiCellError


def _mean(name: str, agent: str) -> float:
    return 1.0 + (zlib.crc32(f"{name}/{agent}".encode()) % 70) / 10  # fixed, varied durations


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("small")
    mdp = compile_shape(SMALL_SHAPE, folder)
    rewards = durations_for(mdp, folder, _mean, var=0.01)
    return mdp, rewards, reference_optimum(mdp, rewards)


@pytest.mark.parametrize("config", [
    TrainingConfig("q-learning", 300, strategy="B-C", averaged_reward=True),
    TrainingConfig("q-learning", 300, strategy="A-C"),
    TrainingConfig("delayed-q", 300, m=1, eps1=0.1),
])
def test_learners_reach_the_policy_iteration_optimum(small, config):
    mdp, rewards, optimum = small
    result = train_seed(mdp, rewards, config, seed=3, optimal_cycle_time=optimum.cycle_time)
    assert result.final_optimal
    assert result.final_cycle_time == pytest.approx(optimum.cycle_time)
    assert 1 <= result.episodes_to_optimal <= config.episodes
    assert result.learning_phase_time == pytest.approx(
        result.trace.cycle_times[:result.episodes_to_optimal].sum())


@pytest.mark.parametrize("config", [TrainingConfig("q-learning", 40, averaged_reward=True),
                                    TrainingConfig("delayed-q", 40, m=2)])
def test_same_seed_same_numbers_and_other_seed_other_numbers(small, config):
    mdp, rewards, optimum = small
    first, again, other = (train_seed(mdp, rewards, config, seed, optimum.cycle_time)
                           for seed in (7, 7, 8))
    np.testing.assert_array_equal(first.trace.total_rewards, again.trace.total_rewards)
    np.testing.assert_array_equal(first.trace.greedy_cycle_times, again.trace.greedy_cycle_times)
    assert not np.array_equal(first.trace.total_rewards, other.trace.total_rewards)


def test_parallel_runs_equal_serial_runs(small):
    mdp, rewards, optimum = small
    config = TrainingConfig("q-learning", 30)
    serial = train_seeds(mdp, rewards, config, [0, 1, 2], optimum.cycle_time, jobs=1)
    parallel = train_seeds(mdp, rewards, config, [0, 1, 2], optimum.cycle_time, jobs=2)
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.trace.total_rewards, b.trace.total_rewards)


def test_exploration_stays_within_the_admissible_actions(small):
    mdp, rewards, _ = small
    learner = QLearner(mdp, 50, np.random.default_rng(0), "A-C")
    learner.begin_episode(0)  # ε = 1: every action is a random admissible one
    for state in range(mdp.n_states):
        if state != mdp.absorbing_state:
            chosen = {learner.act(state) for _ in range(200)}
            assert chosen == set(mdp.admissible_actions(state).tolist())


def test_averaged_reward_is_the_running_mean_of_eq_5_5(small):
    mdp, _, _ = small
    learner = QLearner(mdp, 10, np.random.default_rng(0), "B-C", averaged_reward=True)
    learner.begin_episode(0)
    state, action = mdp.initial_state, int(mdp.admissible_actions(mdp.initial_state)[0])
    nxt = int(mdp.successor[state, action])
    for reward in (-2.0, -4.0, -9.0):
        learner.learn(state, action, reward, nxt)
    assert learner.average[state, action] == pytest.approx(-5.0)
    assert learner.visits[state, action] == 3


def test_delayed_q_updates_after_m_samples_and_then_stops_learning(small):
    mdp, _, _ = small
    learner = DelayedQLearner(mdp, m=2, eps1=1.0)
    # The last action before the absorbing state: its target is the reward alone.
    state, action = next((s, int(a)) for s in range(mdp.n_states)
                         for a in mdp.admissible_actions(s) if mdp.successor[s, a] == mdp.absorbing_state)
    assert learner.q[state, action] == pytest.approx(100.0)  # 1 / (1 - 0.99)
    learner.learn(state, action, -3.0, mdp.absorbing_state)
    assert learner.q[state, action] == pytest.approx(100.0)  # one sample of m = 2: no update yet
    learner.learn(state, action, -5.0, mdp.absorbing_state)
    assert learner.q[state, action] == pytest.approx(-4.0 + 1.0)  # mean of 2 samples + ε1
    learner.learn(state, action, -4.0, mdp.absorbing_state)
    learner.learn(state, action, -4.0, mdp.absorbing_state)  # rejected attempt, no change since
    assert learner.q[state, action] == pytest.approx(-3.0)
    assert not learner.learn_flag[state, action]


@pytest.mark.parametrize("name", STRATEGIES)
def test_strategies_reach_zero_at_the_last_episode(name):
    alpha_trend, epsilon_trend = name.split("-")
    alphas, epsilons = alpha_schedule(alpha_trend, 200), epsilon_schedule(epsilon_trend, 200)
    assert alphas[-1] == 0 and epsilons[-1] == 0
    assert np.all(np.diff(alphas) <= 0) and np.all(np.diff(epsilons) <= 0)
    assert alphas[0] == {"A": 1.0, "B": 0.95}[alpha_trend]
    assert epsilons[0] == {"C": 1.0, "D1": 0.6, "D2": 0.5, "D3": 0.4}[epsilon_trend]


def test_strategy_b_and_d_hold_their_value_for_their_share_of_the_phase():
    alphas = alpha_schedule("B", 101)
    assert np.all(alphas[:86] == 0.95) and alphas[86] < 0.95
    epsilons = epsilon_schedule("D2", 101)
    assert np.all(epsilons[:51] == 0.5) and epsilons[51] < 0.5


def test_unknown_strategy_is_a_user_error(small):
    mdp, _, _ = small
    with pytest.raises(YumiCellError, match="unknown strategy 'B-E'"):
        QLearner(mdp, 10, np.random.default_rng(0), "B-E")


def test_episodes_to_optimal_is_the_start_of_the_final_optimal_run():
    optimum = 10.0
    assert episodes_to_optimal(np.array([12, 10, 11, 10, 10, 10.0]), optimum) == 4
    assert episodes_to_optimal(np.array([10, 10.0]), optimum) == 1
    assert episodes_to_optimal(np.array([10, 10, 11.0]), optimum) is None


def test_regret_moving_average_and_learning_phase():
    np.testing.assert_allclose(regret(np.array([13.0, 11.0, 10.0]), 10.0), [3.0, 4.0, 4.0])
    np.testing.assert_allclose(moving_average(np.arange(1.0, 13.0), 10)[[0, 9, 11]],
                               [1.0, 5.5, 7.5])
    assert learning_phase_time(np.array([5.0, 4.0, 3.0]), 2) == 9.0
    assert learning_phase_time(np.array([5.0]), None) is None


def test_median_counts_a_seed_that_never_converged_as_infinite():
    def runs(*episodes):
        return [SimpleNamespace(episodes_to_optimal=e) for e in episodes]

    assert median_episodes(runs(300, None, 310)) == 310
    assert median_episodes(runs(300, None, None)) is None
    assert median_episodes(runs(300, 320)) == 310


def test_wait_time_goes_to_the_side_that_finishes_first(small):
    mdp, _, _ = small
    split = WaitSplit.of(mdp)  # RobR, RobL are the robot; Op the human
    human, robot = split.wait_times(np.array([[3.0, 5.0, 4.0], [0.0, 0.0, 2.5], [1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(human, [1.0, 0.0, 1.0])
    np.testing.assert_allclose(robot, [0.0, 2.5, 0.0])


def test_episode_loop_records_every_episode_through_the_environment(small):
    mdp, rewards, optimum = small
    env = AssemblyEnv(mdp, rewards, seed=0)
    trace = run_episodes(DelayedQLearner(mdp), env, 12)
    assert trace.total_rewards.shape == (12,) and trace.greedy_cycle_times.shape == (13,)
    assert np.all(trace.cycle_times > 0)
    # A step's durations split into the longest side and the waits of the other.
    assert np.all(trace.human_waits + trace.robot_waits <= trace.cycle_times + 1e-12)


@pytest.fixture
def process_starts(monkeypatch):
    """Every process started (multiprocessing), and a switch that makes further starts fail as
    they do under a process limit (EAGAIN); processes left alive are killed at the end."""
    started, fail_after = [], []
    real_start = multiprocessing.process.BaseProcess.start

    def start(process):
        if fail_after and len(started) >= fail_after[0]:
            raise BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable")
        real_start(process)
        started.append(process)

    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", start)
    yield started, fail_after
    for process in started:
        if process.is_alive():
            process.kill()
            process.join()


def test_worker_count_is_capped_by_the_seeds_and_the_cpus(small, process_starts):
    mdp, rewards, optimum = small
    started, _ = process_starts
    train_seeds(mdp, rewards, TrainingConfig("q-learning", 5), [0, 1], optimum.cycle_time, jobs=50)
    assert len(started) <= min(2, os.cpu_count())


def test_workers_that_cannot_start_are_a_clean_error(small, process_starts):
    mdp, rewards, optimum = small
    started, fail_after = process_starts
    fail_after.append(1)
    with pytest.raises(YumiCellError, match=r"could not start 2 worker processes \(Resource "
                                            r"temporarily unavailable\): lower --jobs"):
        train_seeds(mdp, rewards, TrainingConfig("q-learning", 5), [0, 1, 2], optimum.cycle_time,
                    jobs=2)
    assert len(started) == 1 and not started[0].is_alive()  # the one that started is stopped
