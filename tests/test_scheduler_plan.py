"""Policy iteration and `yumi-cell plan` on the shaker: thesis table 5.9 and §5.2.3."""

import json
import os
import re
from pathlib import Path

import pytest

from conftest import SHAKER, TABLE_5_9, THESIS_DURATIONS
from scheduler.cli import main
from scheduler.metrics import WaitSplit, schedule_indexes
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import schedule_steps
from twin.durations import read_durations, reward_model
from twin.mdp import compile_workflow


@pytest.fixture(scope="module")
def shaker():
    mdp = compile_workflow(SHAKER)
    return mdp, reward_model(mdp, read_durations(THESIS_DURATIONS))


def test_policy_iteration_gives_table_5_9(shaker):
    mdp, rewards = shaker
    optimum = reference_optimum(mdp, rewards)
    steps = schedule_steps(mdp, optimum.path)
    assert [tuple(step[agent] for agent in ("YuMiR", "YuMiL", "Human")) for step in steps] == TABLE_5_9
    # Sum of the step maxima of table 5.1 along table 5.9 (the thesis prints 43.25 s).
    assert optimum.cycle_time == pytest.approx(43.57, abs=1e-9)


def test_wait_times_follow_section_5_2_3(shaker):
    mdp, rewards = shaker
    optimum = reference_optimum(mdp, rewards)
    indexes = schedule_indexes(WaitSplit.of(mdp), rewards.mean[optimum.path])
    # Human idles during Press_Leash (4.525) and Place_inBox (4.25); the robot waits the rest.
    assert indexes.human_wait == pytest.approx(4.525 + 4.25)
    assert indexes.robot_wait == pytest.approx((5.5342 - 3.2) + (7.145 - 6.1) + (8.1175 - 7.744)
                                               + (8.875 - 8.785) + 5.1233)
    assert indexes.throughput_per_hour == pytest.approx(3600 / 43.57)
    assert indexes.human_oee == pytest.approx(0.95 * (1 - indexes.human_wait / 43.57) * 0.98)


def test_plan_cli_json(capsys):
    assert main(["plan", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["cycle_time"] == pytest.approx(43.57)
    assert result["schedule"][0] == {"YuMiR": "Place_C1", "YuMiL": "Wait", "Human": "Place_Glass"}
    assert len(result["schedule"]) == 7


def test_plan_cli_reports_a_missing_file(capsys, tmp_path):
    assert main(["plan", str(SHAKER), "--durations", str(tmp_path / "none.toml")]) == 2
    assert "none.toml" in capsys.readouterr().err


def _strict_json(text):
    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("mean", ["0", "1e-320"])
def test_plan_of_a_zero_or_tiny_cycle_time_has_undefined_rates(capsys, tmp_path, mean):
    # Every mean 0: the cycle time is 0 s and throughput, efficiency, OEE divide by it.
    text = re.sub(r"mean = [0-9.]+", f"mean = {mean}", THESIS_DURATIONS.read_text())
    durations = tmp_path / "zero.toml"
    durations.write_text(text)
    assert main(["plan", str(SHAKER), "--durations", str(durations), "--json"]) == 0
    result = _strict_json(capsys.readouterr().out)
    assert result["throughput_per_hour"] is None
    assert main(["plan", str(SHAKER), "--durations", str(durations)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"throughput +undefined", out) and "inf" not in out


@pytest.mark.parametrize("value", ["-1", "nan", "1e7", "high"])
def test_a_bad_human_variance_is_an_error_about_the_option(capsys, value):
    with pytest.raises(SystemExit) as exit_:
        main(["plan", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--human-var", value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "argument --human-var:" in err and THESIS_DURATIONS.name not in err


@pytest.mark.parametrize(("value", "message"), [
    ("0", "must be 1 to 10,000,000 (about 1 kB of memory each), got 0"),
    ("100000000000", "must be 1 to 10,000,000 (about 1 kB of memory each), got 100,000,000,000"),
    ("1e9", "must be a whole number of states, got '1e9'"),
])
def test_max_search_states_is_bounded(capsys, value, message):
    with pytest.raises(SystemExit) as exit_:
        main(["plan", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--dispatch", "event",
              "--max-search-states", value])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"yumi-cell plan: error: argument --max-search-states: {message} (see yumi-cell plan --help)")


def _durations_refused(capsys, durations):
    """`plan` with this durations file: exit 2 and the one line after the command's prefix."""
    assert main(["plan", str(SHAKER), "--durations", str(durations)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(f"yumi-cell plan: error: {durations}: "), err
    return err.strip()[len(f"yumi-cell plan: error: {durations}: "):]


def test_a_durations_file_that_is_not_a_small_regular_file_is_refused(capsys, tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer
    for durations in (Path("/dev/zero"), fifo, tmp_path):
        assert _durations_refused(capsys, durations).startswith("is not a regular file")
    large = tmp_path / "large.toml"
    large.write_bytes(b"#" * 4 * 2**20 + b"\n")
    assert _durations_refused(capsys, large) == "is larger than 4 MiB, the most a durations table may be"


def test_a_durations_file_nested_too_deeply_is_one_line(capsys, tmp_path):
    durations = tmp_path / "deep.toml"
    durations.write_text("a = " + "[" * 100_000, encoding="utf-8")
    assert _durations_refused(capsys, durations) == "nested too deeply to be a durations table"


@pytest.mark.parametrize(("option", "message"), [
    (["--algorithm", "delayed-q", "--eps1", "inf"], "--eps1 must be over 0 and at most 1e+06 s, got inf"),
    (["--algorithm", "delayed-q", "--eps1", "nan"], "--eps1 must be over 0 and at most 1e+06 s, got nan"),
    (["--algorithm", "delayed-q", "--m", "10000000"], "--m must be at least 1 and at most 1,000,000, got 10000000"),
    (["--algorithm", "model-based", "--jobs", "100000"], "--jobs must be 1 to 1024, got 100000"),
])
def test_train_options_are_bounded(capsys, option, message):
    assert main(["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), *option]) == 2
    assert capsys.readouterr().err.strip() == f"yumi-cell train: error: {message}"
