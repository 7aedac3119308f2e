"""Playback of a schedule in the physics cell (cell/playback.py) and `yumi-cell play`
(scheduler/play_command.py): steps played and checked, arms that meet reported, each product checked
assembled and in the box, the recording read back; the event-driven schedule played the same way."""

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from cell.playback import PlannedJob, PlannedStep, jobs_of_steps, play, play_together
from cell.product import load_product
from cell.simulation import CellSim
from cell.skills import INTERLOCK_TIMEOUT
from cell.subactions import load_skills
from scheduler.cli import main
from scheduler.play_command import planned_events, planned_steps
from scheduler.policy_iteration import reference_optimum
from twin.durations import read_durations, reward_model
from twin.events import EventTwin
from twin.mdp import compile_workflow

SHAKER = Path(__file__).resolve().parents[1] / "assets" / "products" / "shaker" / "workflow.drawio"
CALIBRATED = SHAKER.with_name("calibrated.toml")
AGENTS = ["YuMiR", "YuMiL", "Human"]
# A product of one piece in two steps: the right arm sets the small cap on its seat while the human
# stands a glass on its foot in the press; the left arm boxes the cap.
TWO_STEPS = """
[checks]
position_mm = 4.0
tilt_deg = 6.0

[Place_C1]
result = [{ piece = "small_cap", at = "caps_support.small_cap_seat" }]

[Place_C1.YuMiR]
steps = [
  { do = "finger_pick", piece = "small_cap", from = "cell.small_caps" },
  { do = "place", piece = "small_cap", at = "caps_support.small_cap_seat" },
]

[Place_Glass]
result = [{ piece = "foot", at = "hand_press.bed" }, { piece = "glass", at = "foot.top", yaw = 0 }]

[Box_Cap]
result = [{ piece = "small_cap", at = "box.slot" }]

[Box_Cap.YuMiL]
steps = [
  { do = "finger_pick", piece = "small_cap" },
  { do = "place", piece = "small_cap", at = "box.slot", yaw = 60 },
]

# Both arms press on the same seat at once: they meet over it.
[Press_Right]
result = [{ piece = "large_cap", at = "caps_support.large_cap_seat" }]

[Press_Right.YuMiR]
steps = [{ do = "press", at = "caps_support.small_cap_seat", force = 10, attaches = ["small_cap", "large_cap"] }]

[Press_Left]
result = [{ piece = "large_cap", at = "caps_support.large_cap_seat" }]

[Press_Left.YuMiL]
steps = [{ do = "press", at = "caps_support.small_cap_seat", force = 10, attaches = ["small_cap", "large_cap"] }]
"""


@pytest.fixture(scope="module")
def book(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("skills") / "two_steps.toml"
    path.write_text(TWO_STEPS, encoding="utf-8")
    return load_skills(path, ("YuMiR", "YuMiL"))


@pytest.fixture(scope="module")
def cell() -> CellSim:
    shaker = load_product()
    return CellSim(shaker.layout, shaker.agents)


def test_a_two_step_schedule_plays_and_completes_in_the_box(cell: CellSim, book) -> None:
    cell.reset()
    steps = [PlannedStep({"YuMiR": "Place_C1", "Human": "Place_Glass"}, 5.0, {6: {"Human": 4.0}}),
             PlannedStep({"YuMiL": "Box_Cap"}, 6.0)]
    [product] = play(cell, book, jobs_of_steps(steps), [6], AGENTS, progress=False)
    assert [[(e.agent, e.ok) for e in job] for job in product.jobs] == [
        [("YuMiR", True)], [("Human", True)], [("YuMiL", True)]]
    assert product.complete and product.in_box and product.ok, product.problems
    # Product 6 is boxed in slot 6 (the near row's last); the human took product 6's glass, on its own time.
    cap = cell.piece_body("small_cap", 6, "YuMiL")
    slot, _ = cell.frame("box.slot", 6)
    assert np.linalg.norm(cell.data.xpos[cap][:2] - slot[:2]) < 0.004
    [robot], [human], [boxing] = product.jobs
    assert human.duration == pytest.approx(4.0, abs=0.01)
    # A step lasts as long as its slowest sub-action: the next starts when both have ended.
    first_step_end = max(robot.end, human.end)
    assert boxing.start == pytest.approx(first_step_end)
    assert product.cycle_time == pytest.approx(boxing.end - product.start)
    assert product.wait_times(AGENTS)["YuMiL"] == pytest.approx(first_step_end - product.start)


def test_two_products_are_built_at_once_each_job_on_its_own_pieces(cell: CellSim, book) -> None:
    """A schedule of several products (`play --dispatch pipeline`): the right arm places product 6's
    small cap while the human sets product 5's foot and glass on the press, started once it sees the
    arm's job started; then the left arm boxes product 6's cap (slot 6) once both have ended."""
    cell.reset()
    jobs = [PlannedJob("Place_C1", ("YuMiR",), (), 0.0, 3.2, "sub-action 1", product=6),
            PlannedJob("Place_Glass", ("Human",), (), 0.0, 4.0, "sub-action 2", {5: 4.0}, product=5,
                       after_start=(0,)),
            PlannedJob("Box_Cap", ("YuMiL",), (0, 1), 4.0, 10.0, "sub-action 3", product=6)]
    fifth, sixth = play_together(cell, book, jobs, AGENTS, progress=False)
    assert (fifth.product, sixth.product) == (5, 6)
    [[glass_5]], [[place_6], [boxing_6]] = fifth.jobs, sixth.jobs
    assert place_6.ok and glass_5.ok and boxing_6.ok
    assert glass_5.start == place_6.start  # it waited to see the arm's job started, no more
    assert boxing_6.start == pytest.approx(max(place_6.end, glass_5.end))
    assert sixth.in_box and sixth.ok and not fifth.in_box
    cap = cell.piece_body("small_cap", 6, "YuMiL")
    slot, _ = cell.frame("box.slot", 6)
    assert np.linalg.norm(cell.data.xpos[cap][:2] - slot[:2]) < 0.004
    foot = cell.piece_body("foot", 5, "Human")
    bed, _ = cell.frame("hand_press.bed", 5)
    assert np.linalg.norm(cell.data.xpos[foot][:2] - bed[:2]) < 0.004


def test_a_product_left_out_of_the_box_is_not_in_the_box(cell: CellSim, book) -> None:
    cell.reset()
    [product] = play(cell, book, jobs_of_steps([PlannedStep({"YuMiR": "Place_C1"}, 5.0)]), [1], AGENTS,
                     progress=False)
    assert product.jobs[0][0].ok and not product.in_box and not product.ok
    assert product.problems == ["no sub-action put it at box.slot"]


def test_an_arm_waits_for_the_other_in_its_way_and_never_meets_it(cell: CellSim, book) -> None:
    # Both arms press the same point: the one that comes second waits for the other to move on (the
    # interlock), which stays there past the wait; it fails its step naming the other arm, untouched.
    cell.reset()
    steps = [PlannedStep({"YuMiR": "Press_Right", "YuMiL": "Press_Left"}, 3.0), PlannedStep({"YuMiL": "Box_Cap"}, 6.0)]
    [product] = play(cell, book, jobs_of_steps(steps), [1], AGENTS, progress=False)
    [right], [left], boxing = product.jobs
    assert boxing == []  # the failed step ends the product's cycle
    assert "arm contact" not in (right.cause, left.cause)
    blocked = next(e for e in (right, left) if e.cause == "collision")
    assert blocked.end - blocked.start == pytest.approx(INTERLOCK_TIMEOUT, abs=0.2)
    hit = blocked.detail.split("(")[1].rstrip(")").split(" - ")
    other = cell.arms["left" if blocked.agent == "YuMiR" else "right"]
    # Hits are named by geom, or by body where the geom has no name.
    names = {cell.model.body(b).name for b in other.bodies} | {
        cell.model.geom(g).name for g in range(cell.model.ngeom) if cell.model.geom_bodyid[g] in other.bodies}
    assert set(hit) & names, blocked.detail
    assert not product.ok


def _play(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["play", str(SHAKER), "--durations", str(CALIBRATED), *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_more_products_than_warehouse_cells_is_a_clear_error(tmp_path: Path, capsys) -> None:
    code, _, err = _play(capsys, "--products", "7", "--rrd", str(tmp_path / "out.rrd"))
    assert code == 2
    assert err.strip() == ("yumi-cell play: error: --products: the shaker's warehouses and the box hold 6 products "
                           "(product k from cell k; refilling is not a sub-action of the workflow), got 7")
    assert not (tmp_path / "out.rrd").exists()


def test_a_schedule_file_with_a_step_the_workflow_does_not_admit_is_refused(tmp_path: Path, capsys) -> None:
    assert main(["plan", str(SHAKER), "--durations", str(CALIBRATED), "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    plan["schedule"][0], plan["schedule"][1] = plan["schedule"][1], plan["schedule"][0]
    schedule = tmp_path / "schedule.json"
    schedule.write_text(json.dumps(plan), encoding="utf-8")
    code, _, err = _play(capsys, "--schedule", str(schedule), "--rrd", str(tmp_path / "out.rrd"))
    assert code == 2
    assert f"{schedule}: schedule step 1:" in err and "is not an action the workflow" in err
    assert len(err.strip().splitlines()) == 1


def _recording(path: Path) -> tuple[dict[str, list], dict[str, list[str]]]:
    """Per entity, the translations and the text entries logged."""
    translations: dict[str, list] = {}
    texts: dict[str, list[str]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for column, store in (("Transform3D:translation", translations), ("TextLog:text", texts)):
            if column in batch.schema.names:
                for value in batch.column(column).to_pylist():
                    if value:
                        store.setdefault(chunk.entity_path, []).append(value[0])
    return translations, texts


def _play_quietly(folder: Path, *args: str) -> tuple[int, dict, Path]:
    recording = folder / "assembly.rrd"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["play", str(SHAKER), "--durations", str(CALIBRATED), "--rrd", str(recording), "--json", *args])
    return code, json.loads(out.getvalue()), recording


@pytest.fixture(scope="module")
def main_job(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict, Path]:
    """The README's main job: the calibrated plan, one product played, the recording written."""
    return _play_quietly(tmp_path_factory.mktemp("steps"))


def test_play_assembles_one_shaker_in_the_cell_and_records_it(main_job) -> None:
    code, result, recording = main_job
    assert code == 0, result
    assert (result["products"], result["completed"], result["in_box"]) == (1, 1, 1)
    assert all(step["ok"] for step in result["steps"])
    assert {step["sub_action"] for step in result["steps"]} >= {"Place_C1", "Screw_C1", "Place_inBox"}
    # Executed as planned within the human's draws and the robot's own variation.
    assert result["cycle_times"][0] == pytest.approx(result["planned_cycle_time"], rel=0.25)
    verified = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(recording)],
                              capture_output=True, text=True)
    assert verified.returncode == 0, verified.stderr
    translations, texts = _recording(recording)
    # Every piece the product is made of moved, logged over time from its cell to the box.
    for kind in ("small_cap", "large_cap", "filter", "vortex", "glass", "foot", "manual"):
        (entity,) = [e for e in translations if e.startswith("/cell/") and e.endswith(f"_1_{kind}")]
        assert len(translations[entity]) > 10, entity
    cap = np.array(translations["/cell/small_caps_1_small_cap"])
    slot = np.array(load_product().layout.box.slot_centers()[0])
    assert np.linalg.norm(cap[-1][:2] - slot) < 0.01  # it ends over slot 1 of the box
    assert len(translations["/cell/yumi_link_7_l"]) > 100 and len(translations["/cell/yumi_link_7_r"]) > 100
    for agent in AGENTS:
        assert any("product 1 step" in text for text in texts[f"/agents/{agent}"])
    assert any("complete, in the box" in text for text in texts["/products"])


def test_the_event_driven_schedule_plays_faster_than_the_synchronous_one(main_job, tmp_path: Path) -> None:
    code, result, recording = _play_quietly(tmp_path, "--dispatch", "event")
    assert code == 0, result
    assert (result["dispatch"], result["completed"], result["in_box"]) == ("event", 1, 1)
    assert all(record["ok"] for record in result["steps"]) and not result["never_started"]
    synchronous = main_job[1]
    assert result["planned_cycle_time"] < synchronous["planned_cycle_time"]
    assert result["cycle_times"][0] < synchronous["cycle_times"][0]
    # No step boundaries: some sub-action starts while another sub-agent's is still running.
    records = result["steps"]
    assert any(a["agent"] != b["agent"] and a["start"] < b["start"] < a["end"] - 0.5
               and a["sub_action"] != b["sub_action"] for a in records for b in records)
    verified = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(recording)],
                              capture_output=True, text=True)
    assert verified.returncode == 0, verified.stderr
    _, texts = _recording(recording)
    assert "product 1 sub-action 2: Place_Glass" in texts["/agents/Human"]


def test_a_synchronous_schedule_file_played_event_driven_is_refused(tmp_path: Path, capsys) -> None:
    assert main(["plan", str(SHAKER), "--durations", str(CALIBRATED), "--json"]) == 0
    schedule = tmp_path / "steps.json"
    schedule.write_text(capsys.readouterr().out, encoding="utf-8")
    code, _, err = _play(capsys, "--dispatch", "event", "--schedule", str(schedule), "--rrd", str(tmp_path / "out.rrd"))
    assert code == 2
    assert err.strip() == (f"yumi-cell play: error: {schedule}: a schedule of --dispatch steps, played with "
                           "--dispatch event; pass the same --dispatch as the plan")
    assert not (tmp_path / "out.rrd").exists()


@pytest.mark.parametrize("command", ["play", "adapt", "calibrate"])
def test_a_negative_seed_is_an_error_about_the_option(command: str, tmp_path: Path, capsys) -> None:
    args = {"play": [str(SHAKER), "--durations", str(CALIBRATED), "--rrd", str(tmp_path / "out.rrd")],
            "adapt": [str(SHAKER), "--durations", str(CALIBRATED)], "calibrate": []}[command]
    with pytest.raises(SystemExit) as exit_:
        main([command, *args, "--seed", "-1"])
    assert exit_.value.code == 2
    assert "argument --seed: a seed is a non-negative whole number, got -1" in capsys.readouterr().err
    assert not (tmp_path / "out.rrd").exists()


def test_both_dispatches_draw_the_same_human_durations_for_the_same_sub_action() -> None:
    mdp = compile_workflow(SHAKER)
    rewards = reward_model(mdp, read_durations(CALIBRATED))
    steps = planned_steps(mdp, rewards, reference_optimum(mdp, rewards).path, 3, seed=7)
    events = planned_events(mdp, rewards, EventTwin(mdp, rewards).optimal_schedule(), 3, seed=7)
    human = {job.sub_action: job.human_seconds for job in steps if "Human" in job.agents}
    by_events = {job.sub_action: job.human_seconds for job in events if "Human" in job.agents}
    # The two optima may give a sub-action to different sub-agents (Press_Glass: the human in the
    # synchronous one, the left arm event-driven); what both give the human is drawn alike.
    shared = set(human) & set(by_events)
    assert shared >= {"Place_Glass", "Press_VortexFilter", "Screw_C1", "Screw_C2"}
    assert {name: human[name] for name in shared} == {name: by_events[name] for name in shared}
    assert len({human["Screw_C2"][p] for p in (1, 2, 3)}) == 3  # each product its own draw
    again = planned_steps(mdp, rewards, reference_optimum(mdp, rewards).path, 3, seed=8)
    assert {j.sub_action: j.human_seconds for j in again if "Human" in j.agents} != human
