"""Products as data (cell/product.py, cell/subactions.py check_skills): every mistake in a product's
files is one line naming the file and the key, exit 2, before anything is simulated; a product
folder given by its path works like a bundled one."""

from pathlib import Path

import pytest

from cell.product import load_product
from scheduler.cli import main


def _edit(folder: Path, name: str, old: str, new: str) -> Path:
    path = folder / name
    text = path.read_text(encoding="utf-8")
    assert old in text, old
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


PLACE_C1_PICK = '{ do = "finger_pick", piece = "small_cap", from = "cell.small_caps", opening = 0.021 }'


@pytest.mark.parametrize(("old", "new", "parts"), [
    # A frame that does not exist, with the nearest names.
    ('{ do = "place", piece = "small_cap", at = "caps_support.small_cap_seat" }',
     '{ do = "place", piece = "small_cap", at = "caps_support.small_cap_sea" }',
     ["[Place_C1.YuMiR] step 2 place", "'at': no frame 'caps_support.small_cap_sea'",
      "(nearest: caps_support.small_cap_seat"]),
    # A piece kind that does not exist.
    (PLACE_C1_PICK, PLACE_C1_PICK.replace('piece = "small_cap"', 'piece = "smallcap"'),
     ["[Place_C1.YuMiR] step 1 finger_pick", "no piece named 'smallcap'", "(nearest: small_cap"]),
    # A fixture that does not exist.
    ('at = "hand_press.knob"', 'at = "handpress.knob"', ["[Press_Glass.YuMiL] step 1 press",
                                                          "no frame 'handpress.knob'", "hand_press.knob"]),
    # An attachment that does not exist: the leash is the small cap's to the large cap, not the reverse.
    ('force = 25, attaches = ["small_cap", "large_cap"] }', 'force = 25, attaches = ["large_cap", "small_cap"] }',
     ["[Press_Leash.YuMiR] step 1 press", "declares no press fit or tether of large_cap to small_cap"]),
    ('result = [{ piece = "small_cap", attached_to = "large_cap" }]',
     'result = [{ piece = "small_cap", attached_to = "glass" }]',
     ["[Press_Leash] result[0]", "no press fit or tether of small_cap to glass"]),
    # A thread that does not exist.
    ('{ do = "screw", piece = "small_cap", thread = "large_cap.spout" }',
     '{ do = "screw", piece = "small_cap", thread = "large_cap.spot" }',
     ["[Screw_C1.YuMiR] step 7 screw", "no thread 'large_cap.spot'", "(nearest: large_cap.spout)"]),
    # A robot panel of the workflow with no steps in the skills.
    ('[Place_C1.YuMiR]\nsteps = [\n  ' + PLACE_C1_PICK + ',\n'
     '  { do = "place", piece = "small_cap", at = "caps_support.small_cap_seat" },\n]\n', '',
     ["[Place_C1.YuMiR]", "selects YuMiR for Place_C1, and the skills file has no steps for it"]),
    # A sub-action of the workflow the skills file lacks entirely: no row skipped in silence.
    ("[Screw_C2]\n", "[Screw_Cap]\n", ["[Screw_C2]", "has this sub-action and the skills file has no table for it"]),
    # A sub-action in the skills file that the workflow lacks.
    ("[checks]", '[Polish_Glass]\nresult = [{ piece = "glass", at = "cell.glasses" }]\n\n[checks]',
     ["[Polish_Glass]", "has no panel Polish_Glass"]),
    # An arm the workflow does not select for that sub-action.
    ("[Place_C2]\n", "[Place_C1.YuMiL]\nsteps = [" + PLACE_C1_PICK + "]\n\n[Place_C2]\n",
     ["[Place_C1.YuMiL]", "no panel of Place_C1 in the workflow", "selects YuMiL"]),
    # An arm waited on that is not an arm of the workflow.
    ('{ do = "wait_for", presented_by = "YuMiL" }', '{ do = "wait_for", presented_by = "YuMiM" }',
     ["[Screw_C1.YuMiR] step 2 wait_for", "'YuMiM' is not an arm", "(nearest: YuMiR, YuMiL)"]),
    # A press with a tool the gripper does not have.
    ('force = 20, attaches = ["filter", "large_cap"], tool = "vacuum" }',
     'force = 20, attaches = ["filter", "large_cap"], tool = "laser" }',
     ["[Press_Filter.YuMiL] step 3 press", "'tool' is one of fingers, vacuum"]),
    # A pick from a warehouse whose piece is another.
    (PLACE_C1_PICK, PLACE_C1_PICK.replace("cell.small_caps", "cell.large_caps"),
     ["[Place_C1.YuMiR] step 1 finger_pick", "cell.large_caps holds large_cap pieces, not the small_cap"]),
    # A check tolerance that would fail every run, and one so wide that no run could fail it.
    ("position_mm = 4.0", "position_mm = -1", ["[checks]", "'position_mm' must be a finite number, at least 0.01 and at most 20 mm, got -1"]),
    ("tilt_deg = 6.0", "tilt_deg = 180", ["[checks]", "'tilt_deg' must be a finite number, at least 0.01 and at most 30 degrees, got 180"]),
    ('position_mm = 37, tilt_deg = 180 }]', 'position_mm = 370, tilt_deg = 180 }]',
     ["[Place_Manual] result[0]", "'position_mm' must be a finite number, at least 0.01 and at most 100 mm"]),
    # Numbers past what the arm can do: a force no collaborative press gives, a length past the
    # arm's reach, an acceleration above the arm's limits, a yaw of many turns, a vector too short.
    ("force = 25,", "force = 1e308,", ["[Press_Leash.YuMiR] step 1 press", "'force' must be a finite number, at least 0.1 and at most 100 N"]),
    ("grasp_height = 0.095,", "grasp_height = 1e300,", ["[Press_Glass.YuMiL] step 5 finger_pick",
                                                        "'grasp_height' must be a finite number, at least 0 and at most 0.559 m"]),
    ("fraction = 0.5, loaded = true }", "fraction = 1e-400, loaded = true }",
     ["[Press_Glass.YuMiL] step 4 acc_set", "'fraction' must be a finite number, at least 0.01 and at most 1"]),
    # A flag that is not true or false.
    ("fraction = 0.5, loaded = true }", "fraction = 0.5, loaded = 1 }", ["[Press_Glass.YuMiL] step 4 acc_set", "'loaded'"]),
    ("yaw = -135,", "yaw = 1e9,", ["'yaw' must be a finite number, at least -360 and at most 360 degrees, got 1000000000.0"]),
    # A press whose free travel is past the arm's reach.
    ("travel = 0.04 }", "travel = 5 }", ["[Press_Glass.YuMiL] step 1 press", "'travel' must be a finite number, at least 0 and at most 0.559 m"]),
    # A place's retreat is one length up, a release's three.
    ("approach = 0.04, retreat = 0.01 }", "approach = 0.04, retreat = -1 }",
     ["[Press_Vortex.YuMiR] step 2 place", "'retreat' must be a finite number, at least"]),
    ("retreat = [0, 0.12, 0.06]", "retreat = [0, 0.12]", ["[Screw_C1.YuMiL] step 6 release", "'retreat' must be 3 numbers"]),
    ("retreat = [0, 0.12, 0.06]", "retreat = [0, 0.12, nan]", ["[Screw_C1.YuMiL] step 6 release", "'retreat' must be a finite number"]),
])
def test_a_skills_mistake_is_one_line_before_any_physics(shaker_copy: Path, capsys, no_physics, old: str, new: str,
                                                         parts: list[str]) -> None:
    skills = _edit(shaker_copy, "skills.toml", old, new)
    err = _one_line_error(capsys, ["calibrate", "--product", str(shaker_copy), "--cells", "1"])
    assert err.startswith(f"yumi-cell calibrate: error: {skills}: "), err
    for part in parts:
        assert part in err, err


@pytest.mark.parametrize(("old", "new", "parts"), [
    # An attachment whose parent site is missing.
    ('site = "cup"', 'site = "cupp"', ["press_fits[0].site: no site 'cupp' on the large_cap", "(nearest: cup)"]),
    # A warehouse an arm picks from without a target for it (which `reach` would check).
    ('pitch = [0.08, 0.08]\ntargets = [{ arm = "right", at = [0, 0, 0], yaw = -30, tool = "vacuum" }]',
     "pitch = [0.08, 0.08]", ["the right arm picks from cell.vortexes", "warehouses.vortexes.targets"]),
    # A fixture an arm works at without a target for it.
    ('targets = [{ arm = "left", site = "knob", yaw = -60 }]', "",
     ["the left arm works at hand_press.knob", "fixtures.hand_press.targets"]),
    ('targets = [{ arm = "left", at = [0, 0, 0.13], yaw = 60 }]', "", ["the left arm works at box.slot", "box.targets"]),
])
def test_a_product_file_mistake_is_one_line_before_any_physics(shaker_copy: Path, capsys, no_physics, old: str,
                                                               new: str, parts: list[str]) -> None:
    _edit(shaker_copy, "product.toml", old, new)
    err = _one_line_error(capsys, ["play", "--product", str(shaker_copy), "--rrd", str(shaker_copy / "out.rrd")])
    assert str(shaker_copy) in err
    for part in parts:
        assert part in err, err
    assert not (shaker_copy / "out.rrd").exists()


def test_a_workflow_of_another_robot_is_refused(shaker_copy: Path, capsys, no_physics) -> None:
    workflow = shaker_copy / "workflow.drawio"
    workflow.write_text(workflow.read_text(encoding="utf-8").replace("YuMi", "IRB"), encoding="utf-8")
    err = _one_line_error(capsys, ["reach", "--product", str(shaker_copy)])
    assert f"{workflow}: sub-agents: IRBR and IRBL are the arms of a robot 'IRB'" in err
    assert "this cell's robot is 'YuMi'" in err


def test_an_unknown_product_names_the_known_ones(capsys) -> None:
    err = _one_line_error(capsys, ["compile", "--product", "shakr"])
    assert "--product shakr: no such product folder" in err and "bracket, shaker" in err


def test_a_product_without_a_calibrated_table_says_how_to_make_one(shaker_copy: Path, capsys) -> None:
    (shaker_copy / "calibrated.toml").unlink()
    err = _one_line_error(capsys, ["plan", "--product", str(shaker_copy)])
    assert "has no calibrated.toml yet" in err and f"yumi-cell calibrate --product {shaker_copy} --out" in err


def test_a_product_folder_by_its_path_is_the_product(shaker_copy: Path) -> None:
    product = load_product(shaker_copy)
    assert product.files.folder == shaker_copy and product.layout.path == shaker_copy / "product.toml"
    assert product.skills.source == shaker_copy / "skills.toml"
    assert (product.agents.arms, product.agents.humans) == ({"YuMiR": "right", "YuMiL": "left"}, ("Human",))


def test_the_products_counts_come_from_its_data() -> None:
    """Six cells per shaker warehouse and six box slots; the bracket's warehouses have four cells."""
    assert load_product().layout.max_products == 6
    assert load_product("bracket").layout.max_products == 4


def test_a_product_without_threads_runs_its_sub_actions_in_the_cell() -> None:
    """The bracket (press fits only: no thread, no tether) in physics: its first press, from the
    WIP the human builds, ends well with its fit switched on, planned stretches and all."""
    from cell.calibration import RunTask, human_setup, run_task
    from cell.simulation import CellSim

    bracket = load_product("bracket")
    cell = CellSim(bracket.layout, bracket.agents)
    task = RunTask("Press_Peg", ("YuMiR",), 2, 0, human_setup(bracket.mdp, "Press_Peg", ("YuMiR",), "Human"),
                   0.0, 0.0, 0)
    result = run_task(cell, bracket.skills, task)
    assert [e.ok for e in result.executions] == [True]
    assert any(event.kind == "snap" for event in cell.assembly.events)
