"""Duration calibration: the WIPs runs start from, the durations table it writes (read by `plan`
unchanged), and the `yumi-cell calibrate` command's JSON output, recording and determinism
(cell/calibration.py, cell/commands.py)."""

import json
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from cell.calibration import (CalibrationRow, RunTask, calibration_tasks, durations_toml, human_setup, reference_means,
                              robot_setup, run_groups, run_task, setup_path)
from cell.product import Product, load_product
from cell.simulation import CellSim
from cell.skills import ACTIVITIES
from conftest import CALIBRATED, SHAKER, THESIS_DURATIONS
from scheduler.cli import main
from twin.durations import read_durations, reward_model
from twin.mdp import WAIT, AssemblyMDP

ROW_KEYS = {"sub_action", "agent", "runs", "successes", "mean", "var", "reference_mean", "failures", "by_setup",
            "split"}
HUMAN_TABLE = SHAKER.with_name("human.toml")
# One cheap robot sub-action, whose WIP is the null one (no human setup).
PLACE_C1_ONLY = ("--sub-actions", "Place_C1")


@pytest.fixture(scope="module")
def shaker() -> Product:
    return load_product()


@pytest.fixture(scope="module")
def mdp(shaker: Product) -> AssemblyMDP:
    return shaker.mdp


def thesis_means() -> dict[tuple[str, str], float]:
    return reference_means(THESIS_DURATIONS)


def calibrate_json(capsys: pytest.CaptureFixture[str], *options: str) -> dict:
    code = main(["calibrate", "--cells", "1", "--json", *options])
    output = json.loads(capsys.readouterr().out)
    assert code == (0 if all(not row["failures"] for row in output["rows"]) else 1)
    return output


# ---- the WIP a run starts from ----------------------------------------------------------------


def test_place_c2_starts_after_place_c1(mdp: AssemblyMDP) -> None:
    assert setup_path(mdp, "Place_C2", ("YuMiR",)) == (("Place_C1",),)


def test_place_inbox_starts_from_the_product_complete_but_for_it(mdp: AssemblyMDP) -> None:
    steps = setup_path(mdp, "Place_inBox", ("YuMiL",))
    done = [name for step in steps for name in step]
    everything_else = set(mdp.sub_actions) - {WAIT, "Place_inBox"}
    # Each once, with one of the workflow's two ways of pressing the filter and the vortex in.
    assert sorted(done) in (sorted(everything_else - {"Press_Filter", "Press_Vortex"}),
                            sorted(everything_else - {"Press_VortexFilter"}))
    # In an order the workflow admits: the caps before what is pressed into them, the glass before its press.
    for before, after in [("Place_C1", "Place_C2"), ("Place_C2", "Press_Leash"), ("Place_Glass", "Press_Glass"),
                          ("Screw_C1", "Screw_C2")]:
        assert done.index(before) < done.index(after)


def test_the_robots_build_the_same_wips_where_the_workflow_lets_them(shaker: Product, mdp: AssemblyMDP) -> None:
    """Press_Leash's WIP (both caps on the support) built by the human, kinematically, or by the right
    arm, which the workflow gives Place_C1 and Place_C2; Place_C1 starts from the null WIP, so it has
    no robot-built setup of its own."""
    assert human_setup(mdp, "Press_Leash", ("YuMiR",), "Human") == ((("Human", "Place_C1"),), (("Human", "Place_C2"),))
    robots = robot_setup(mdp, "Press_Leash", ("YuMiR",), shaker.agents)
    assert [dict(step) for step in robots] == [{"YuMiR": "Place_C1"}, {"YuMiR": "Place_C2"}]
    assert robot_setup(mdp, "Place_C1", ("YuMiR",), shaker.agents) is None
    # A step that only the human can do (Place_Glass) stays the human's; one the arms share is theirs.
    steps = [dict(step) for step in robot_setup(mdp, "Place_inBox", ("YuMiL",), shaker.agents)]
    assert {"Human": "Place_Glass"} in [{a: s for a, s in step.items() if s == "Place_Glass"} for step in steps]
    assert any(step.get("YuMiR") == step.get("YuMiL") == "Press_VortexFilter" for step in steps) or \
        any(step.get("YuMiR") == "Press_Vortex" for step in steps)
    tasks = calibration_tasks(mdp, shaker.agents, [("Place_C1", ("YuMiR",)), ("Press_Leash", ("YuMiR",))], [1, 2], 1,
                              (0.0, 0.0), 0)
    assert [(t.sub_action, t.built_by) for t in tasks] == [("Place_C1", "human")] * 2 + \
        [("Press_Leash", "human")] * 2 + [("Press_Leash", "robot")] * 2


def test_a_sub_action_the_workflow_never_admits_by_that_arm_is_refused(mdp: AssemblyMDP) -> None:
    with pytest.raises(KeyError, match="never admits Place_C1 by YuMiL"):
        setup_path(mdp, "Place_C1", ("YuMiL",))


def test_a_run_from_a_shared_setup_gives_the_numbers_of_a_run_built_alone(shaker: Product, mdp: AssemblyMDP) -> None:
    """Press_Vortex goes on from the state Press_Filter's run kept after the human's Place_C1,
    Place_C2 and Press_Leash (a leash tethered: attachments restored too), perturbed alike."""
    cell, book = CellSim(shaker.layout, shaker.agents), shaker.skills
    filter_run, vortex_run = (RunTask(name, (agent,), 2, 0, human_setup(mdp, name, (agent,), "Human"), 1.0, 2.0, 3)
                              for name, agent in (("Press_Filter", "YuMiL"), ("Press_Vortex", "YuMiR")))
    built: dict = {}
    run_task(cell, book, filter_run, built)
    alone = run_task(cell, book, vortex_run)
    alone_state = (cell.data.qpos.copy(), [(e.kind, e.name, e.time) for e in cell.assembly.events])
    shared = run_task(cell, book, vortex_run, built)
    assert [e.ok for e in alone.executions + shared.executions] == [True, True]
    assert shared.sim_time == alone.sim_time
    np.testing.assert_array_equal(cell.data.qpos, alone_state[0])
    assert [(e.kind, e.name, e.time) for e in cell.assembly.events] == alone_state[1]
    assert any(kind == "tether" for kind, _, _ in alone_state[1])
    # Only the human's Press_Filter was simulated again before the timed run.
    assert shared.total_sim_time < alone.total_sim_time - 3.0


def test_runs_are_grouped_by_cell_and_run_and_split_to_keep_every_job_busy(shaker: Product, mdp: AssemblyMDP) -> None:
    book = shaker.skills
    tasks = [RunTask(name, agents, cell, run, human_setup(mdp, name, agents, "Human"), 0.0, 0.0, 0)
             for name, agents in book.robot_runs() for cell in (1, 2) for run in range(2)]
    groups = run_groups(tasks, 2)
    assert len(groups) == 4 and sorted(i for g in groups for i in g) == list(range(len(tasks)))
    assert all(len({(tasks[i].cell, tasks[i].run) for i in group}) == 1 for group in groups)
    one_cell = [t for t in tasks if (t.cell, t.run) == (1, 0)]
    halves = run_groups(one_cell, 2)
    assert len(halves) == 2 and sum(map(len, halves)) == len(one_cell)
    # Runs whose setups start alike come together (Place_C2 just before Press_Leash, which goes on from it).
    order = [one_cell[i].sub_action for group in halves for i in group]
    assert order.index("Press_Leash") == order.index("Place_C2") + 1


# ---- the durations table ----------------------------------------------------------------------


def _synthetic_rows() -> list[CalibrationRow]:
    """A row per robot (sub-action, arm) of thesis table 5.1, each with three made-up durations."""
    return [CalibrationRow(name, agent, durations=[0.9 * mean, mean, 1.1 * mean], runs=3)
            for (name, agent), mean in thesis_means().items() if agent != "Human"]


@pytest.fixture
def calibrated_table(tmp_path: Path) -> Path:
    path = tmp_path / "calibrated.toml"
    path.write_text(durations_toml(_synthetic_rows(), read_durations(HUMAN_TABLE), "made up\nfor the test"),
                    encoding="utf-8")
    return path


def test_durations_toml_reads_back_with_the_simulated_means_and_the_human_rows(calibrated_table: Path) -> None:
    table = read_durations(calibrated_table)
    human = read_durations(HUMAN_TABLE)
    for row in _synthetic_rows():
        duration = table.entries[(row.sub_action, row.agent)]
        assert duration.mean == pytest.approx(row.mean, abs=1e-4)
        assert duration.var == pytest.approx(np.var(row.durations, ddof=1), abs=1e-6)
    for key, duration in human.entries.items():
        assert table.entries[key] == duration
    assert calibrated_table.read_text(encoding="utf-8").startswith("# made up\n# for the test\n")


def test_the_calibrated_table_drives_the_mdp_and_plan(calibrated_table: Path, mdp: AssemblyMDP,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    rewards = reward_model(mdp, read_durations(calibrated_table))
    assert np.all(rewards.expected_duration[rewards.expected_duration > 0] > 0.5)
    assert main(["plan", "--durations", str(calibrated_table)]) == 0
    assert "Place_inBox" in capsys.readouterr().out


# ---- yumi-cell calibrate ----------------------------------------------------------------------


def test_calibrate_json_lists_each_row_with_its_statistics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "durations.toml"
    output = calibrate_json(capsys, *PLACE_C1_ONLY, "--out", str(out))
    assert set(output) == {"rows", "sim_time", "wall_time", "out"}
    [row] = output["rows"]
    assert set(row) == ROW_KEYS
    assert (row["sub_action"], row["agent"], row["runs"], row["successes"]) == ("Place_C1", "YuMiR", 1, 1)
    assert row["failures"] == [] and row["var"] == 0.0
    assert row["reference_mean"] == thesis_means()[("Place_C1", "YuMiR")]
    assert 0.5 * row["reference_mean"] <= row["mean"] <= 3 * row["reference_mean"]
    # Where the time went, from the simulated ticks (issue 18): it adds up to the mean.
    assert set(row["split"]) == set(ACTIVITIES)
    assert sum(row["split"].values()) == pytest.approx(row["mean"], abs=1e-6)
    # The run's simulated time holds the sub-action and the settling before it.
    assert row["mean"] <= output["sim_time"] and output["wall_time"] > 0
    assert output["out"] == str(out)
    assert read_durations(out).entries[("Place_C1", "YuMiR")].mean == pytest.approx(row["mean"], abs=1e-4)


def test_calibrate_with_the_same_seed_and_perturbation_gives_the_same_numbers(
        capsys: pytest.CaptureFixture[str]) -> None:
    options = (*PLACE_C1_ONLY, "--seed", "7", "--perturb", "3", "10")
    first, second = (calibrate_json(capsys, *options) for _ in range(2))
    assert first["rows"] == second["rows"] and first["sim_time"] == second["sim_time"]
    unperturbed = calibrate_json(capsys, *PLACE_C1_ONLY)
    # The perturbation does move the pieces: the run differs.
    assert unperturbed["rows"][0]["mean"] != first["rows"][0]["mean"]


def test_calibrate_rrd_records_the_moving_pieces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = tmp_path / "calibration.rrd"
    assert main(["calibrate", "--cells", "1", *PLACE_C1_ONLY, "--rrd", str(recording)]) == 0
    assert f"recording written to {recording}" in capsys.readouterr().out
    translations: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(recording).stream():
        batch = chunk.to_record_batch()
        if "Transform3D:translation" in batch.schema.names:
            for value in batch.column("Transform3D:translation").to_pylist():
                if value:
                    translations.setdefault(chunk.entity_path, []).append(value[0])
    small_cap = np.array(translations["/cell/small_caps_1_small_cap"])
    # Logged over time: from its pocket, lifted over the support, set on its seat.
    assert len(small_cap) > 10
    assert small_cap[:, 2].max() - small_cap[0, 2] >= 0.1
    assert np.linalg.norm(small_cap[-1, :2] - small_cap[0, :2]) > 0.05


def test_a_calibration_with_an_unmeasured_row_writes_no_table(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    # The fingers close 10 cm above the small cap: Place_C1 fails, so there is no robot duration for it.
    skills = tmp_path / "skills.toml"
    text = SHAKER.with_name("skills.toml").read_text(encoding="utf-8")
    pick = '{ do = "finger_pick", piece = "small_cap", from = "cell.small_caps", opening = 0.021 }'
    assert pick in text
    skills.write_text(text.replace(pick, pick.replace("piece =", "grasp_height = 0.1, piece =")), encoding="utf-8")
    out = tmp_path / "durations.toml"
    code = main(["calibrate", "--cells", "1", *PLACE_C1_ONLY, "--skills", str(skills), "--out", str(out)])
    assert code == 1 and not out.exists()
    assert f"not writing {out}: no successful run of Place_C1 (YuMiR)" in capsys.readouterr().err


def test_the_shipped_calibrated_table_has_every_robot_row_and_plans(shaker: Product,
                                                                   capsys: pytest.CaptureFixture) -> None:
    """The shaker's calibrated.toml (written by `yumi-cell calibrate --out`) holds a simulated row for
    every robot sub-action and arm of the skills file, the human's from table 5.1, and `plan` takes it."""
    table = read_durations(CALIBRATED)
    robot_rows = {(name, agent) for name, agents in shaker.skills.robot_runs() for agent in agents}
    assert robot_rows <= set(table.entries)
    human = read_durations(HUMAN_TABLE)
    assert {key: table.entries[key] for key in human.entries} == human.entries
    thesis = thesis_means()
    # Simulated, not copied from table 5.1.
    assert all(table.entries[key].mean != thesis[key] for key in robot_rows)
    assert main(["plan", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cycle_time"] > 0


def test_ticks_planned_ahead_give_the_numbers_of_ticks_run_one_by_one(shaker: Product, mdp: AssemblyMDP,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The executor steps the ticks that every skill planned ahead without the attachments' update
    and the watch while the state shows nothing for them; a perturbed Press_Filter (a vacuum pick,
    a place, a press that snaps a fit) ends in the same state, at the same time, with the same
    events, as with every tick run through both."""
    import cell.executor as executor

    cell, book = CellSim(shaker.layout, shaker.agents), shaker.skills
    task = RunTask("Press_Filter", ("YuMiL",), 3, 0, human_setup(mdp, "Press_Filter", ("YuMiL",), "Human"),
                   1.0, 2.0, 5)
    ticks, checked = [], []
    step_physics, check_step = cell.step_physics, cell.check_step
    monkeypatch.setattr(cell, "step_physics", lambda: ticks.append(1) or step_physics())
    monkeypatch.setattr(cell, "check_step", lambda: checked.append(1) or check_step())
    fast = run_task(cell, book, task)
    fast_state = (cell.data.qpos.copy(), [(e.kind, e.name, e.time) for e in cell.assembly.events])
    unchecked = len(ticks) - len(checked)
    monkeypatch.setattr(executor, "_run_planned", lambda *args: False)
    ticks.clear(), checked.clear()
    slow = run_task(cell, book, task)
    assert len(ticks) == len(checked)
    assert fast.executions[0].ok and slow.executions[0].ok
    assert fast.sim_time == slow.sim_time
    np.testing.assert_array_equal(cell.data.qpos, fast_state[0])
    assert [(e.kind, e.name, e.time) for e in cell.assembly.events] == fast_state[1]
    assert any(kind == "snap" for kind, _, _ in fast_state[1])
    assert unchecked > 0.3 * len(ticks)  # the planned stretches are most of the run
