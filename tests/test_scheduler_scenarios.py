"""Scenarios of thesis §5.2.2 on the compiled shaker MDP, and `yumi-cell train`."""

import json
import re

import numpy as np
import pytest
import rerun as rr

from conftest import SHAKER, THESIS_DURATIONS
from scheduler.cli import main
from scheduler.policy_iteration import reference_optimum
from scheduler.scenarios import build_scenario, free_pair_count, restrict
from twin.durations import read_durations, reward_model
from twin.errors import YumiCellError
from twin.mdp import compile_workflow


@pytest.fixture(scope="module")
def shaker():
    mdp = compile_workflow(SHAKER)
    rewards = reward_model(mdp, read_durations(THESIS_DURATIONS))
    return mdp, rewards, reference_optimum(mdp, rewards)


@pytest.mark.parametrize(("thesis_n", "free_pairs"), [(6, 6), (55, 55), (326, 327)])
def test_scenarios_have_their_free_pairs_and_keep_the_optimal_path(shaker, thesis_n, free_pairs):
    mdp, rewards, optimum = shaker
    scenario = build_scenario(mdp, optimum, thesis_n)
    assert scenario.free_pairs == free_pairs
    restricted = scenario.mdp
    # A restriction only removes pairs, and never leaves a state without an action.
    assert np.all(restricted.admissible <= mdp.admissible)
    live = np.arange(mdp.n_states) != mdp.absorbing_state
    assert restricted.admissible[live].any(axis=1).all()
    assert reference_optimum(restricted, rewards).path == optimum.path


def test_restriction_is_deterministic_and_nested(shaker):
    mdp, _, optimum = shaker
    six, again, fifty_five = (restrict(mdp, optimum, n) for n in (6, 6, 55))
    np.testing.assert_array_equal(six.successor, again.successor)
    assert np.all(six.admissible <= fifty_five.admissible)


def test_an_impossible_scenario_is_a_user_error(shaker):
    mdp, _, optimum = shaker
    with pytest.raises(YumiCellError, match="no restriction with exactly 1 free"):
        restrict(mdp, optimum, 1)
    assert free_pair_count(mdp) == 327


def test_train_cli_json_and_rrd(capsys, tmp_path):
    rrd = tmp_path / "curves.rrd"
    code = main(["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm",
                 "q-learning", "--averaged-reward", "--scenario", "6", "--episodes", "60",
                 "--seeds", "2", "--jobs", "1", "--json", "--rrd", str(rrd)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["free_pairs"] == 6 and out["optimal_cycle_time"] == pytest.approx(43.57)
    assert len(out["episodes_to_optimal"]) == 2 and len(out["final_cycle_time"]) == 2
    assert all(e is None or 1 <= e <= 60 for e in out["episodes_to_optimal"])
    recording = rr.chunk.RrdReader(rrd)
    entities = {str(chunk.entity_path) for chunk in recording.stream()}
    assert {"/seed_0/regret", "/seed_1/total_reward", "/seed_1/human_wait"} <= entities


def test_train_cli_text_names_n(capsys):
    assert main(["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm",
                 "delayed-q", "--scenario", "55", "--episodes", "80", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    assert "scenario n = 55: 55 free state-action pairs" in out
    assert "median episodes to optimal" in out


@pytest.mark.parametrize(("option", "message"), [(["--episodes", "0"], "--episodes must be at least 1"),
                                                 (["--m", "0"], "--m must be at least 1"),
                                                 (["--seeds", "0"], "--seeds and --jobs")])
def test_train_cli_rejects_bad_settings_with_exit_2(capsys, option, message):
    code = main(["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm",
                 "delayed-q", "--scenario", "6", *option])
    assert code == 2
    assert message in capsys.readouterr().err


def _train(*options):
    return main(["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm",
                 "q-learning", "--jobs", "1", *options])


@pytest.mark.parametrize(("option", "message"), [
    (["--episodes", "1000000000000"], r"--episodes must be at most 1000000, got 1000000000000 "
                                      r"\(its records would need 43.7 TiB per seed\)"),
    (["--seeds", "1000000000"], r"--seeds must be at most 1000, got 1000000000 "
                                r"\(its records would need 43.7 TiB\)"),
    (["--seeds", "1000", "--episodes", "1000000"], r"would keep 44.7 GiB of per-episode records, "
                                                   r"over the limit of 4 GiB"),
])
def test_train_refuses_runs_too_large_for_memory_before_any_work(capsys, monkeypatch, option,
                                                                 message):
    monkeypatch.setattr("scheduler.commands.compile_from_args", None)  # no work may start
    assert _train(*option) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1


@pytest.mark.parametrize("where", ["under a file", "a directory"])
def test_train_checks_its_rrd_output_before_training(capsys, monkeypatch, tmp_path, where):
    (tmp_path / "notes.txt").write_text("a file, not a folder")
    rrd = tmp_path / "notes.txt" / "curves.rrd" if where == "under a file" else tmp_path
    monkeypatch.setattr("scheduler.commands.train_seeds", None)  # no training may start
    assert _train("--scenario", "6", "--episodes", "5", "--seeds", "1", "--rrd", str(rrd)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(rrd if where == "a directory" else rrd.parent) in err
