"""Dynamic assignment (thesis chapter 7, scheduler/adaptation.py) and `yumi-cell adapt`: memories,
the tiring human, the reference, the summary, the command's JSON, figure and errors."""

import errno
import json
import os
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scheduler.adapt_command import DEFAULT_FATIGUE
from scheduler.adaptation import TiringHuman, adapt, gives_human, probe_schedule, reference_cycle_times, summarise
from scheduler.human_model import FifoMemories, SharedFactor
from scheduler.cli import main
from scheduler.policy_iteration import reference_optimum
from twin.atomic import PendingOutput
from twin.durations import Duration, read_durations, reward_model
from twin.mdp import AssemblyMDP, compile_workflow

ASSETS = Path(__file__).resolve().parents[1] / "assets"
SHAKER = ASSETS / "products" / "shaker" / "workflow.drawio"
THESIS = ASSETS / "products" / "shaker" / "reference.toml"
HUMAN = frozenset({"Human"})


@pytest.fixture(scope="module")
def mdp() -> AssemblyMDP:
    return compile_workflow(SHAKER)


@pytest.fixture(scope="module")
def table():
    return read_durations(THESIS)


def test_a_memory_starts_as_the_static_assignment_and_forgets_first_in_first_out(table) -> None:
    memories = FifoMemories(table, HUMAN, 3)
    key = ("Place_C1", "Human")
    assert memories.twin_table().entries[key] == table.entries[key]
    for seconds in (10.0, 20.0, 30.0, 40.0):
        memories.record(*key, seconds)
    # Length 3: the table's mean and 10 s are gone.
    assert memories.twin_table().entries[key].mean == pytest.approx(30.0)
    assert memories.twin_table().entries[("Place_C1", "YuMiR")] == table.entries[("Place_C1", "YuMiR")]


def test_the_human_tires_as_a_step_after_the_given_product(table) -> None:
    human = TiringHuman(table, HUMAN, after=4, factor=1.5)
    key, robot = ("Screw_C2", "Human"), ("Place_C1", "YuMiR")
    assert human.table_at(4).entries[key].mean == table.entries[key].mean
    assert human.table_at(5).entries[key].mean == pytest.approx(1.5 * table.entries[key].mean)
    assert human.table_at(5).entries[robot] == table.entries[robot]


def test_the_default_fatigue_changes_the_reference_schedule(mdp: AssemblyMDP, table) -> None:
    """A step that left the optimum where it was would test nothing."""
    fresh = reference_optimum(mdp, reward_model(mdp, table)).path
    tired = TiringHuman(table, HUMAN, after=0, factor=DEFAULT_FATIGUE).table_at(1)
    assert reference_optimum(mdp, reward_model(mdp, tired)).path != fresh


def test_policy_iteration_on_memories_follows_the_reference_until_the_human_tires(mdp: AssemblyMDP, table) -> None:
    # A human without variance: every measurement is its mean, so before the step the twin is the truth.
    reference, runs = adapt(mdp, TiringHuman(table, HUMAN, after=3, factor=1.5), ["policy-iteration"], ["fifo"], [2],
                            products=6, tests=2, human_var=0.0, seed=0, jobs=1)
    assert reference[:3] == [reference[0]] * 3 and reference[3] > reference[2] + 5
    [summary] = summarise(runs, reference, tolerance=0.3)
    assert summary.p_reference[:3] == [1.0, 1.0, 1.0] and all(summary.within_tolerance[:3])
    # The first tired product still runs the schedule learned on the fresh human's durations.
    assert summary.p_reference[3] == 0.0 and summary.mean_cycle_times[3] > reference[3]
    assert [len(run.cycle_times) for run in runs] == [6, 6]


def test_the_reference_is_policy_iteration_on_the_true_durations(mdp: AssemblyMDP, table) -> None:
    human = TiringHuman(table, HUMAN, after=1, factor=2.0)
    truth = reference_optimum(mdp, reward_model(mdp, human.table_at(2))).cycle_time
    assert reference_cycle_times(mdp, human, None, 2) == [pytest.approx(43.57, abs=0.01), truth]


def _adapt_json(capsys: pytest.CaptureFixture[str], *options: str) -> dict:
    assert main(["adapt", str(SHAKER), "--durations", str(THESIS), "--json", *options]) == 0
    return json.loads(capsys.readouterr().out)


SMALL = ("--algorithm", "q-learning", "policy-iteration", "--memory", "2", "--products", "4",
         "--fatigue-after", "2", "--tests", "2")
# The same with both estimators: what --jobs and --ray must agree on.
BOTH = (*SMALL, "--estimator", "fifo", "shared-factor")


def test_adapt_json_has_the_reference_and_every_technique_per_product(capsys) -> None:
    result = _adapt_json(capsys, *SMALL, "--jobs", "1")
    assert [r["product"] for r in result["reference"]] == [1, 2, 3, 4]
    assert [(t["algorithm"], t["estimator"], t["memory"]) for t in result["techniques"]] == [
        ("q-learning", "fifo", 2), ("policy-iteration", "fifo", 2)]
    for technique in result["techniques"]:
        assert [p["product"] for p in technique["products"]] == [1, 2, 3, 4]
        assert set(technique["products"][0]) == {"product", "mean_cycle_time", "p_reference", "within_tolerance",
                                                 "probing"}
        assert technique["changes_detected_per_test"] == 0.0  # FIFO detects nothing
    assert 0 < result["max_learning_wall_time"] < result["reference"][0]["cycle_time"]


def test_adapt_gives_the_same_numbers_for_the_same_seed_with_one_process_or_two(capsys) -> None:
    one = _adapt_json(capsys, *BOTH, "--jobs", "1")
    two = _adapt_json(capsys, *BOTH, "--jobs", "2")
    one.pop("max_learning_wall_time"), two.pop("max_learning_wall_time")
    assert one == two
    other_seed = _adapt_json(capsys, *BOTH, "--jobs", "2", "--seed", "1")
    other_seed.pop("max_learning_wall_time")
    assert other_seed != one


def test_adapt_plot_writes_the_figure_as_a_png(tmp_path: Path, capsys) -> None:
    figure = tmp_path / "figure.png"
    _adapt_json(capsys, *SMALL, "--plot", str(figure))
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the sweep starts: what it checks must be refused before any work."""
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the sweep started")

    monkeypatch.setattr("scheduler.adapt_command.adapt", refuse)


@pytest.mark.parametrize(("options", "message"), [
    (("--fatigue-after", "30"), "--fatigue-after must be 0 to --products (20), got 30"),
    (("--memory", "8", "0"), "--memory lengths must be 1 to 10000, got 8 0"),
    (("--memory", "1000000000"), "--memory lengths must be 1 to 10000, got 1000000000"),
    (("--tests", "1000000000"), "--tests must be 1 to 1000, got 1000000000"),
    (("--tests", "0"), "--tests must be 1 to 1000, got 0"),
    (("--products", "1001"), "--products must be 1 to 1000, got 1001"),
    (("--change-products", "0"), "--change-products must be 1 to 1000, got 0"),
    (("--probe-horizon", "-1"), "--probe-horizon must be 0 to 1000 products, got -1"),
    (("--jobs", "0"), "--jobs must be 1 to 1024, got 0"),
    (("--jobs", "100000"), "--jobs must be 1 to 1024, got 100000"),
    (("--fatigue", "-1"), "--fatigue must be a factor from 0.1 to 10, got -1"),
    (("--fatigue", "1e308"), "--fatigue must be a factor from 0.1 to 10, got 1e+308"),
    (("--fatigue", "nan"), "--fatigue must be a factor from 0.1 to 10, got nan"),
    (("--fatigue", "0.01"), "--fatigue must be a factor from 0.1 to 10, got 0.01"),
    (("--tolerance", "inf"), "--tolerance must be 0 to 1e+06 s (the longest a sub-action may last), got inf"),
    (("--tolerance", "-0.5"), "--tolerance must be 0 to 1e+06 s (the longest a sub-action may last), got -0.5"),
    (("--algorithm", "q-learning", "delayed-q", "policy-iteration", "--memory", *map(str, range(1, 15)),
      "--tests", "1000", "--products", "1000"),
     "42000 runs (--algorithm × --estimator × --memory × --tests) of --products 1000 would keep 10 GiB of records, over the "
     "limit of 4 GiB: use fewer memories, tests or products"),
])
def test_adapt_refuses_settings_out_of_bounds_before_any_work(options: tuple[str, ...], message: str, capsys,
                                                               no_work: None) -> None:
    assert main(["adapt", str(SHAKER), "--durations", str(THESIS), *options]) == 2
    assert capsys.readouterr().err.strip() == f"yumi-cell adapt: error: {message}"


def test_the_largest_fatigue_accepted_keeps_the_numbers_finite(tmp_path: Path, capsys) -> None:
    """Every human mean at the table's bound (twin.durations.MAX_MEAN_S) and ten times slower once
    tired: strict JSON (no Infinity) and no numpy overflow."""
    text = THESIS.read_text(encoding="utf-8")
    slow = re.sub(r"(Human = \{ mean = )[0-9.]+", r"\g<1>1e6", text)
    assert slow != text
    durations = tmp_path / "slow.toml"
    durations.write_text(slow, encoding="utf-8")
    with np.errstate(all="raise"):
        code = main(["adapt", str(SHAKER), "--durations", str(durations), "--json", *TINY, "--fatigue", "10"])
    assert code == 0
    result = json.loads(capsys.readouterr().out, parse_constant=_refuse_constant)
    assert result["reference"][1]["cycle_time"] > 10 * 1e6


def _refuse_constant(constant: str) -> None:
    raise AssertionError(f"not strict JSON: {constant}")


# The fastest run: policy iteration only, two products.
TINY = ("--algorithm", "policy-iteration", "--memory", "2", "--products", "2", "--fatigue-after", "1",
        "--tests", "1", "--jobs", "1")


def test_two_outputs_on_one_file_are_refused_before_any_work(tmp_path: Path, capsys, no_work: None) -> None:
    figure = tmp_path / "out.png"
    figure.write_bytes(b"earlier figure")
    (tmp_path / "link.rrd").symlink_to(figure)
    os.link(figure, tmp_path / "hard.rrd")
    for rrd in (figure, tmp_path / "link.rrd", tmp_path / "hard.rrd"):
        code = main(["adapt", str(SHAKER), "--durations", str(THESIS), *TINY, "--plot", str(figure), "--rrd", str(rrd)])
        assert code == 2
        assert capsys.readouterr().err.strip() == (f"yumi-cell adapt: error: {rrd}: is also the --plot output; "
                                                   "give --rrd a file of its own")
    assert figure.read_bytes() == b"earlier figure"


def test_a_recording_that_cannot_be_written_leaves_the_earlier_figure(tmp_path: Path, capsys,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    figure, recording = tmp_path / "out.png", tmp_path / "out.rrd"
    figure.write_bytes(b"earlier figure")
    recording.write_bytes(b"earlier recording")
    write_bytes = PendingOutput.write_bytes

    def disk_full_under_the_recording(self: PendingOutput, data: bytes) -> None:
        if self.target == recording:
            with self.naming_errors():
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        write_bytes(self, data)

    monkeypatch.setattr(PendingOutput, "write_bytes", disk_full_under_the_recording)
    code = main(["adapt", str(SHAKER), "--durations", str(THESIS), *TINY, "--plot", str(figure),
                 "--rrd", str(recording)])
    assert code == 2
    # The lines before it are the sweep's progress.
    assert capsys.readouterr().err.strip().splitlines()[-1] == (f"yumi-cell adapt: error: {recording}: cannot be "
                                                                "written (No space left on device)")
    assert figure.read_bytes() == b"earlier figure" and recording.read_bytes() == b"earlier recording"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["out.png", "out.rrd"]  # no temporary file left


def test_plot_without_matplotlib_is_refused_before_any_work(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch,
                                                            no_work: None) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` raises ImportError
    figure = tmp_path / "out.png"
    code = main(["adapt", str(SHAKER), "--durations", str(THESIS), *TINY, "--plot", str(figure)])
    assert code == 2
    assert capsys.readouterr().err.strip() == ("yumi-cell adapt: error: --plot: needs matplotlib, which is not "
                                               "installed: python3 -m pip install -e '.[plots]'")
    assert not figure.exists()


def test_memories_are_kept_per_human_sub_action_only(table) -> None:
    memories = FifoMemories(table, HUMAN, 4)
    assert all(agent == "Human" for _, agent in memories.memories)
    assert len(memories.memories) == sum(agent == "Human" for _, agent in table.entries)
    assert np.all([len(m) == 4 for m in memories.memories.values()])


def test_adapt_on_a_local_ray_instance_gives_the_numbers_of_local_processes(capsys) -> None:
    """`--ray` without an address starts a local Ray instance (a few seconds): the same seed gives
    the same JSON as local processes."""
    local = _adapt_json(capsys, *BOTH, "--jobs", "2")
    on_ray = _adapt_json(capsys, *BOTH, "--jobs", "2", "--ray")
    local.pop("max_learning_wall_time"), on_ray.pop("max_learning_wall_time")
    assert on_ray == local


def test_ray_at_an_address_where_there_is_none_is_a_clear_error(capsys) -> None:
    code = main(["adapt", str(SHAKER), "--durations", str(THESIS), *SMALL, "--ray", "127.0.0.1:1"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and err.startswith("yumi-cell adapt: error: --ray: cannot reach the Ray cluster at 127.0.0.1:1")


def test_the_shared_factor_carries_a_slowdown_measured_on_some_sub_actions_to_the_others(table) -> None:
    estimates = SharedFactor(table, HUMAN, 10)
    measured, unmeasured = ("Screw_C1", "Human"), ("Place_C1", "Human")
    assert estimates.twin_table().entries[unmeasured].mean == pytest.approx(table.entries[unmeasured].mean)
    for _ in range(4):  # only Screw_C1 timed, 1.3 times its fresh mean
        estimates.record(*measured, 1.3 * table.entries[measured].mean)
    # A step of 1.3 at 0.5 s: the detector fires, and the memories forget the fresh worker.
    assert estimates.alarms and estimates.factor() == pytest.approx(1.3, abs=0.01)
    believed = estimates.twin_table().entries
    assert believed[unmeasured].mean == pytest.approx(1.3 * table.entries[unmeasured].mean, rel=0.01)
    assert believed[("Place_C1", "YuMiR")] == table.entries[("Place_C1", "YuMiR")]
    # FIFO, fed the same, still believes the fresh worker in what it did not measure.
    fifo = FifoMemories(table, HUMAN, 10)
    for _ in range(4):
        fifo.record(*measured, 1.3 * table.entries[measured].mean)
    assert fifo.twin_table().entries[unmeasured].mean == pytest.approx(table.entries[unmeasured].mean)
    # Not measured since the change, it is less certain than what was.
    assert estimates.uncertainty(unmeasured) / believed[unmeasured].mean > estimates.uncertainty(measured) / believed[measured].mean


def test_a_steady_human_raises_no_alarm_and_keeps_the_estimates_calm(table) -> None:
    rng = np.random.default_rng(0)
    estimates = SharedFactor(table, HUMAN, 10)
    keys = [key for key in estimates.memories]
    for _ in range(2000):  # about 400 products of the shaker's human
        key = keys[rng.integers(len(keys))]
        fresh = table.entries[key]
        estimates.record(*key, float(rng.normal(fresh.mean, np.sqrt(fresh.var))))
    assert estimates.alarms == [] and estimates.factor() == pytest.approx(1.0, abs=0.02)


def test_a_human_who_drifts_or_recovers_changes_as_told(table) -> None:
    key = ("Screw_C2", "Human")
    drift = TiringHuman(table, HUMAN, after=2, factor=1.4, change="drift", span=4)
    assert [round(drift.factor_at(p), 2) for p in range(1, 9)] == [1.0, 1.0, 1.1, 1.2, 1.3, 1.4, 1.4, 1.4]
    recovery = TiringHuman(table, HUMAN, after=2, factor=1.4, change="recovery", span=3)
    assert [recovery.factor_at(p) for p in range(1, 8)] == [1.0, 1.0, 1.4, 1.4, 1.4, 1.0, 1.0]
    assert recovery.table_at(4).entries[key].mean == pytest.approx(1.4 * table.entries[key].mean)


def test_with_the_shared_factor_every_technique_is_back_on_the_reference_soon_after_the_step(capsys) -> None:
    result = _adapt_json(capsys, "--algorithm", "policy-iteration", "q-learning", "--estimator", "fifo",
                         "shared-factor", "--memory", "10", "--products", "9", "--tests", "2", "--jobs", "2")
    by = {(t["algorithm"], t["estimator"]): t["products"] for t in result["techniques"]}
    for technique in ("policy-iteration", "q-learning"):
        # Product 5 is the first tired one, run on what product 4 taught; 6 may measure on purpose
        # what the change left unknown; from 7 on, within the tolerance (the must-show).
        assert all(p["within_tolerance"] for p in by[technique, "shared-factor"][6:])
        assert not any(p["within_tolerance"] for p in by[technique, "fifo"][4:8])


def test_a_probe_measures_an_uncertain_sub_action_only_where_it_could_pay(mdp: AssemblyMDP, table) -> None:
    best = reference_optimum(mdp, reward_model(mdp, table)).path
    # Place_Manual, which the optimum leaves to the robot, made just slower (0.5 %) than where the
    # optimum would give it to the human: within the 5 % a sub-action not measured since a change may be off.
    key = ("Place_Manual", "Human")
    assert not gives_human(mdp, best, key)
    low, high = 0.0, table.entries[key].mean
    for _ in range(40):  # bisection on where the optimum starts giving it to the human
        middle = (low + high) / 2
        low, high = ((middle, high) if gives_human(mdp, reference_optimum(mdp, reward_model(mdp, _with_mean(
            table, key, middle))).path, key) else (low, middle))
    near = _with_mean(table, key, 1.005 * high)
    best = reference_optimum(mdp, reward_model(mdp, near)).path
    estimates = SharedFactor(near, HUMAN, 10)
    # The table's memories: every sub-action known well, nothing probed.
    assert probe_schedule(mdp, estimates, best, None, horizon=10) is None
    estimates.memories[key].clear()  # as after a detected change: nothing known of it since
    probe = probe_schedule(mdp, estimates, best, None, horizon=10)
    assert probe is not None and gives_human(mdp, probe, key)
    assert probe_schedule(mdp, estimates, best, None, horizon=0) is None  # no future to gain in


def _with_mean(table, key, mean: float):
    return replace(table, entries={**table.entries, key: Duration(mean, table.entries[key].var)})
