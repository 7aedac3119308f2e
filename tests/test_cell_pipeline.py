"""Several shakers at once in the physics cell: the plan `plan --dispatch pipeline` writes, played
with `play --schedule`; what the cell shares between products (a warehouse a human carries from, two
caps supports given as data)."""

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import CALIBRATED, SHAKER
from cell.executor import Job, execute_jobs, execute_step, pose_error
from cell.product import load_product
from cell.simulation import CellSim
from scheduler.cli import main
from scheduler.pipeline_command import plan_products
from twin.durations import read_durations, reward_model

# Executed within this fraction of the planned makespan: two products' 60 s carry the human's drawn
# durations (0.5 s standard deviation each) and the robot's own variation; six products keep to 3 %
# (issue 23, docs/results.md).
PLANNED_WITHIN = 0.05


def _quietly(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def two_at_once(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("pipeline")
    code, out, _ = _quietly("plan", str(SHAKER), "--durations", str(CALIBRATED), "--products", "2",
                            "--dispatch", "pipeline", "--json")
    assert code == 0
    schedule = folder / "two.json"
    schedule.write_text(out, encoding="utf-8")
    return schedule, json.loads(out)


def test_two_shakers_planned_at_once_are_played_from_the_plan_file(two_at_once, tmp_path: Path) -> None:
    schedule, plan = two_at_once
    code, out, _ = _quietly("play", str(SHAKER), "--durations", str(CALIBRATED), "--dispatch", "pipeline",
                            "--schedule", str(schedule), "--rrd", str(tmp_path / "two.rrd"), "--json")
    result = json.loads(out)
    assert code == 0, result["problems"]
    assert (result["products"], result["completed"], result["in_box"]) == (2, 2, 2)
    assert all(step["ok"] for step in result["steps"]) and not result["never_started"]
    assert result["planned_makespan"] == pytest.approx(plan["makespan"])
    assert result["makespan"] == pytest.approx(plan["makespan"], rel=PLANNED_WITHIN)
    # The products overlap: the second starts long before the first is boxed.
    second = min(step["start"] for step in result["steps"] if step["product"] == 2)
    assert second < result["cycle_times"][0] - 10.0


def test_a_pipelined_schedule_that_double_books_an_arm_is_refused(two_at_once, tmp_path: Path) -> None:
    schedule, plan = two_at_once
    entries = plan["schedule"]
    first = next(e for e in entries if e["product"] == 1 and e["agent"] == "YuMiR")
    later = next(e for e in entries if e["product"] == 2 and e["sub_action"] == first["sub_action"])
    later["start"], later["end"] = first["start"], first["end"]
    bad = tmp_path / "double.json"
    bad.write_text(json.dumps(plan), encoding="utf-8")
    code, _, err = _quietly("play", str(SHAKER), "--durations", str(CALIBRATED), "--dispatch", "pipeline",
                            "--schedule", str(bad), "--rrd", str(tmp_path / "never.rrd"))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(bad) in err and "overlaps" in err and "YuMiR" in err
    assert not (tmp_path / "never.rrd").exists()


def test_the_human_carries_a_glass_with_the_manual_in_it_to_the_press() -> None:
    # The manual put into a glass still standing in its warehouse cell goes with the glass.
    product = load_product()
    cell = CellSim(product.layout, product.agents)
    [manual_in], [carried] = execute_jobs(cell, product.skills, [
        Job("Place_Manual", ("YuMiL",)), Job("Place_Glass", ("Human",), (0,), 5.5)], 1)
    assert manual_in.ok and carried.ok, (manual_in.detail, carried.detail)
    manual = cell.piece_body("manual", 1)
    distance, tilt = pose_error(cell, manual, "glass.inside", 0.0, 1, "Human", False)
    assert distance < 35.0 and tilt < 50.0  # where Place_Manual's result says it may lie
    glass, bed = cell.piece_body("glass", 1), cell.frame("hand_press.bed", 1)[0]
    assert np.linalg.norm(cell.data.xpos[glass][:2] - bed[:2]) < 0.004


def test_a_manual_the_human_lets_go_over_a_glass_lands_in_it_and_goes_with_the_glass() -> None:
    # Let go 2 mm over the glass's floor: it must fall the 2 mm (a piece asleep in a still hand wakes
    # for nothing when the hand opens), or it stays hovering, not in the glass, and is left behind.
    product = load_product()
    cell = CellSim(product.layout, product.agents)
    manual = cell.piece_body("manual", 2)
    runs = execute_jobs(cell, product.skills, [Job("Manual_ready", ("Human",), human_seconds=7.98),
                                               Job("Place_Manual", ("Human",), (0,), 10.25)], 2)
    assert all(e.ok for run in runs for e in run)
    assert pose_error(cell, manual, "glass.inside", 0.0, 2, "Human", False)[0] < 0.5
    [carried] = execute_jobs(cell, product.skills, [Job("Place_Glass", ("Human",), human_seconds=6.82)], 2)
    assert carried[0].ok, carried[0].detail
    assert pose_error(cell, manual, "glass.inside", 0.0, 2, "Human", False)[0] < 0.5


def test_the_left_arm_presses_a_glass_with_the_labelled_manual_in_it_and_carries_both_back() -> None:
    # Cell 4, as a learner in the cell built it: the label on the manual leaning in the glass was an
    # obstacle where it had been for the path of the carried glass's foot ("no clear move to the
    # goal"); what rests in a carried piece goes with it.
    product = load_product()
    cell = CellSim(product.layout, product.agents)
    steps = [{"YuMiR": "Manual_ready", "Human": "Place_C1"}, {"YuMiR": "Place_C2", "YuMiL": "Place_Manual"},
             {"YuMiR": "Press_Leash", "Human": "Place_Glass"}, {"YuMiR": "Press_VortexFilter", "YuMiL": "Press_VortexFilter"},
             {"YuMiL": "Press_Glass", "Human": "Screw_C1"}]
    human = {"Place_C1": 5.0, "Place_Glass": 5.62, "Screw_C1": 8.8}
    for step in steps:
        done = execute_step(cell, product.skills, step, 4, {"Human": human[step["Human"]]} if "Human" in step else {})
        assert all(e.ok for e in done), [(e.sub_action, e.agent, e.detail) for e in done]
    manual = cell.piece_body("manual", 4)
    assert pose_error(cell, manual, "glass.inside", 0.0, 4, "YuMiL", False)[0] < 37.0


@pytest.fixture
def two_caps_supports(shaker_copy: Path) -> Path:
    """The shaker with a second caps support, as a user adds one: a line in its product file."""
    product_file = shaker_copy / "product.toml"
    text = product_file.read_text(encoding="utf-8")
    assert "[fixtures.caps_support]\n" in text
    product_file.write_text(text.replace("[fixtures.caps_support]\n",
                                         "[fixtures.caps_support]\ncopies = [[0.26, 0.0]]\n"), encoding="utf-8")
    return shaker_copy


def test_a_product_with_two_caps_supports_holds_both_at_once(two_caps_supports: Path, tmp_path: Path) -> None:
    product = load_product(two_caps_supports)
    assert product.layout.fixture_copies["caps_support"] == 2
    two = plan_products(product, reward_model(product.mdp, read_durations(CALIBRATED)), 2, 10.0)
    first, second = ((h.start, h.end) for h in two.schedule.holds if h.fixture == "caps_support")
    assert first[0] < second[1] and second[0] < first[1]  # held at once
    assert {two.copy_of[k, "caps_support"] for k in (1, 2)} == {1, 2}
    # The plan says what the second support buys: the same products with one.
    code, out, _ = _quietly("plan", "--product", str(two_caps_supports), "--durations", str(CALIBRATED),
                            "--products", "2", "--dispatch", "pipeline", "--json")
    plan = json.loads(out)
    assert code == 0 and plan["fixture_copies"] == {"caps_support": 2}
    assert plan["makespan"] == pytest.approx(two.schedule.makespan)
    assert plan["one_copy_each"]["makespan"] > plan["makespan"] + 1.0
    # And the cell builds them so: product 2 on the second support.
    code, out, _ = _quietly("play", "--product", str(two_caps_supports), "--durations", str(CALIBRATED),
                            "--products", "2", "--dispatch", "pipeline", "--rrd", str(tmp_path / "two.rrd"), "--json")
    result = json.loads(out)
    assert code == 0, result["problems"]
    assert (result["completed"], result["in_box"]) == (2, 2)
