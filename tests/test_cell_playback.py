"""Playback of a schedule in the physics cell (cell/playback.py) and `yumi-cell play`
(scheduler/play_command.py): steps played and checked, arms that meet reported, each product checked
assembled and in the box, the recording read back."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from cell.layout import load_layout
from cell.playback import PlannedStep, play
from cell.simulation import CellSim
from cell.subactions import load_skills
from scheduler.cli import main

SHAKER = Path(__file__).resolve().parents[1] / "assets" / "workflows" / "shaker.drawio"
CALIBRATED = SHAKER.parents[1] / "durations" / "calibrated.toml"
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
    return load_skills(path)


@pytest.fixture(scope="module")
def cell() -> CellSim:
    return CellSim(load_layout())


def test_a_two_step_schedule_plays_and_completes_in_the_box(cell: CellSim, book) -> None:
    cell.reset()
    steps = [PlannedStep({"YuMiR": "Place_C1", "Human": "Place_Glass"}, 5.0, {2: {"Human": 4.0}}),
             PlannedStep({"YuMiL": "Box_Cap"}, 6.0)]
    [product] = play(cell, book, steps, [2], AGENTS, progress=False)
    assert [[(e.agent, e.ok) for e in step] for step in product.steps] == [
        [("YuMiR", True), ("Human", True)], [("YuMiL", True)]]
    assert product.complete and product.in_box and product.ok, product.problems
    # Product 2 is boxed in slot 2; the human took product 2's glass, on its own time.
    cap = cell.piece_body("small_cap", 2, "YuMiL")
    slot, _ = cell.frame("box.slot", 2)
    assert np.linalg.norm(cell.data.xpos[cap][:2] - slot[:2]) < 0.004
    human = product.steps[0][1]
    assert human.duration == pytest.approx(4.0, abs=0.01)
    # A step lasts as long as its slowest sub-action; the cycle, as long as its steps.
    step_ends = [max(e.end for e in step) for step in product.steps]
    assert product.cycle_time == pytest.approx(step_ends[-1] - product.start)
    assert product.wait_times(AGENTS)["YuMiL"] == pytest.approx(step_ends[0] - product.start)


def test_a_product_left_out_of_the_box_is_not_in_the_box(cell: CellSim, book) -> None:
    cell.reset()
    [product] = play(cell, book, [PlannedStep({"YuMiR": "Place_C1"}, 5.0)], [1], AGENTS, progress=False)
    assert product.steps[0][0].ok and not product.in_box and not product.ok
    assert product.problems == ["no sub-action put it at box.slot"]


def test_arms_that_meet_fail_their_step_as_an_arm_contact(cell: CellSim, book) -> None:
    cell.reset()
    steps = [PlannedStep({"YuMiR": "Press_Right", "YuMiL": "Press_Left"}, 3.0), PlannedStep({"YuMiL": "Box_Cap"}, 6.0)]
    [product] = play(cell, book, steps, [1], AGENTS, progress=False)
    [executions] = product.steps  # the failed step ends the product's cycle
    causes = {e.agent: e.cause for e in executions}
    assert "arm contact" in causes.values(), causes
    contact = next(e for e in executions if e.cause == "arm contact")
    touched = cell.model.body(contact.detail.split("touched ")[1].split(" ")[0]).id
    assert touched in cell.arms["left" if contact.agent == "YuMiR" else "right"].bodies
    assert not product.ok


def _play(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["play", str(SHAKER), "--durations", str(CALIBRATED), *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_more_products_than_warehouse_cells_is_a_clear_error(tmp_path: Path, capsys) -> None:
    code, _, err = _play(capsys, "--products", "7", "--rrd", str(tmp_path / "out.rrd"))
    assert code == 2
    assert err.strip() == ("yumi-cell play: error: --products: the warehouses hold 6 products "
                           "(product k from cell k, thesis §4.3), got 7")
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


def test_play_assembles_one_shaker_in_the_cell_and_records_it(tmp_path: Path, capsys) -> None:
    """The README's main job: the calibrated plan, one product played, the recording written."""
    recording = tmp_path / "assembly.rrd"
    code, out, _ = _play(capsys, "--rrd", str(recording), "--json")
    result = json.loads(out)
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
    slot = np.array(load_layout().box.slot_centers()[0])
    assert np.linalg.norm(cap[-1][:2] - slot) < 0.01  # it ends over slot 1 of the box
    assert len(translations["/cell/yumi_link_7_l"]) > 100 and len(translations["/cell/yumi_link_7_r"]) > 100
    for agent in AGENTS:
        assert any("product 1 step" in text for text in texts[f"/agents/{agent}"])
    assert any("complete, in the box" in text for text in texts["/products"])
