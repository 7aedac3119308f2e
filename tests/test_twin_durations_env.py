"""Duration tables, the rewards they give, and the environment step of the twin."""

import dm_env
import numpy as np
import pytest

from conftest import SHAKER, THESIS_DURATIONS
from twin.durations import read_durations, reward_model
from twin.env import AssemblyEnv
from twin.errors import DurationsError, InadmissibleActionError
from twin.mdp import compile_workflow


@pytest.fixture(scope="module")
def shaker():
    return compile_workflow(SHAKER)


@pytest.fixture(scope="module")
def thesis_rewards(shaker):
    return reward_model(shaker, read_durations(THESIS_DURATIONS))


def action(mdp, *vector):
    return next(a for a in range(mdp.n_actions) if mdp.action_vector(a) == vector)


def test_expected_reward_is_minus_the_longest_sub_action(shaker, thesis_rewards):
    # Table 5.1: bimanual Press_VortexFilter lasts max(7.744, 5.239); Manual_ready by the human 8.1175.
    a = action(shaker, "Press_VortexFilter", "Press_VortexFilter", "Manual_ready")
    assert thesis_rewards.expected_reward[a] == pytest.approx(-8.1175)
    b = action(shaker, "Press_VortexFilter", "Press_VortexFilter", "Wait")
    assert thesis_rewards.expected_reward[b] == pytest.approx(-7.744)


def test_human_variance_option_changes_only_the_humans(shaker):
    table = read_durations(THESIS_DURATIONS)
    high = reward_model(shaker, table, human_var=1.0)
    low = reward_model(shaker, table)
    human = shaker.sub_agents.index("Human")
    busy = shaker.action_table[:, human] != 0
    assert np.allclose(high.std[busy, human], 1.0) and np.allclose(low.std[busy, human], 0.5)
    arms = [0, 1]
    assert np.array_equal(high.std[:, arms], low.std[:, arms])
    assert np.array_equal(high.mean, low.mean)


def test_samples_are_seeded_truncated_gaussians(shaker, thesis_rewards):
    a = action(shaker, "Place_C1", "Wait", "Place_Glass")
    draws = [thesis_rewards.sample_durations(a, np.random.default_rng(7)) for _ in range(2)]
    assert np.array_equal(draws[0], draws[1])
    rng = np.random.default_rng(1)
    many = np.array([thesis_rewards.sample_durations(a, rng) for _ in range(4000)])
    assert many[:, 1].max() == 0  # YuMiL waits
    assert many[:, 0].mean() == pytest.approx(3.2, abs=0.01)
    assert many[:, 2].std() == pytest.approx(0.5, abs=0.03)
    assert many.min() >= 0


@pytest.mark.parametrize("text, message", [
    ("[Place_C1\nYuMiR = { mean = 3.2 }", r"not valid TOML"),
    ("[Place_C1]\nYuMiR = { mean = 3.2 }\n", r"\[Place_C1\] YuMiR: expected \{ mean"),
    ("[Place_C1]\nYuMiR = { mean = -1, var = 0.01 }\n", r"\[Place_C1\] YuMiR: 'mean' must be >= 0"),
    ("[Place_C1]\nYuMiR = { mean = 'x', var = 0.01 }\n", r"'mean' must be a finite number"),
    ("[Place_C1]\nYuMiR = { mean = 3.2, var = 0.01 }\n", r"\[Place_C1\]: no duration for sub-agent Human"),
    ("[Weld]\nYuMiR = { mean = 3.2, var = 0.01 }\n", r"\[Weld\]: sub-action is not in workflow"),
    # A misspelt sub-agent used to be dropped silently, and with it the user's number.
    ("[Place_C1]\nHumna = { mean = 3.9, var = 0.25 }\n",
     r"\[Place_C1\] Humna: sub-agent Humna is not in workflow .*workflow.drawio.*: Place_C1 is "
     r"executed by YuMiR, Human"),
    # YuMiL is in the workflow, but no panel of Place_C1 selects it: the number would be unused.
    ("[Place_C1]\nYuMiL = { mean = 3.2, var = 0.01 }\n",
     r"\[Place_C1\] YuMiL: workflow .* does not let YuMiL execute Place_C1 .*YuMiR, Human"),
    ("[Wait]\nYuMiR = { mean = 1.0, var = 0.0 }\n", r"\[Wait\]: Wait is implicit"),
])
def test_bad_durations_are_one_line_naming_the_table(shaker, tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(DurationsError, match=message) as error:
        reward_model(shaker, read_durations(path))
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def test_env_follows_dm_env_and_reaches_the_finished_product(shaker, thesis_rewards):
    env = AssemblyEnv(shaker, thesis_rewards, seed=3)
    step = env.reset()
    assert step.first() and step.observation == shaker.initial_state
    total, steps = 0.0, 0
    while not step.last():
        a = int(env.admissible_actions()[0])
        expected_next = shaker.successor[env.state, a]
        step = env.step(a)
        assert step.observation == expected_next
        assert step.reward == pytest.approx(-env.last_durations.max())
        total += step.reward
        steps += 1
    assert step.step_type == dm_env.StepType.LAST and step.observation == shaker.absorbing_state
    assert total < 0 and steps >= 7
    assert env.action_spec().num_values == 82 and env.observation_spec().num_values == 58


def test_env_same_seed_same_rewards(shaker, thesis_rewards):
    def rollout(seed):
        env = AssemblyEnv(shaker, thesis_rewards, seed=seed)
        step, rewards = env.reset(), []
        while not step.last():
            step = env.step(int(env.admissible_actions()[-1]))
            rewards.append(step.reward)
        return rewards

    assert rollout(5) == rollout(5)
    assert rollout(5) != rollout(6)


def test_inadmissible_action_is_a_clear_error(shaker, thesis_rewards):
    env = AssemblyEnv(shaker, thesis_rewards, seed=0)
    env.reset()
    screw = action(shaker, "Wait", "Wait", "Screw_C2")
    with pytest.raises(InadmissibleActionError, match=r"\[Wait, Wait, Screw_C2\] is not admissible in state 0"):
        env.step(screw)
    with pytest.raises(InadmissibleActionError, match="action 999"):
        env.step(999)


@pytest.mark.parametrize("spec, message", [
    ("mean = 1" + "0" * 400 + ", var = 0.01", r"'mean' must be at most 1000000 s"),
    ("mean = 1e308, var = 0.01", r"'mean' must be at most 1000000 s"),
    ("mean = 3.2, var = 1e7", r"'var' must be at most 1000000 s²"),
    ("mean = nan, var = 0.01", r"'mean' must be a finite number"),
    ("mean = 3.2, var = inf", r"'var' must be a finite number"),
], ids=["mean 10**400", "mean 1e308", "var 1e7", "mean nan", "var inf"])
def test_durations_beyond_the_bounds_are_refused(tmp_path, spec, message):
    # Bounded so that the sum over any schedule stays finite (1e308 overflowed in the greedy path).
    path = tmp_path / "bad.toml"
    path.write_text(f"[Place_C1]\nYuMiR = {{ {spec} }}\n")
    with pytest.raises(DurationsError, match=message) as error:
        read_durations(path)
    assert str(path) in str(error.value) and "[Place_C1] YuMiR" in str(error.value)
