"""The cell's sub-commands and the layout file's user errors."""

import argparse
import dataclasses
import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

from cell import commands
from cell.layout import DEFAULT_LAYOUT, LayoutError, load_layout
from cell.rerun_scene import geom_entity_path
from cell.scene import compile_scene
from scheduler.cli import main
from twin.errors import YumiCellError


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="yumi-cell")
    commands.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def scene_outputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("scene")
    assert _run(["scene", "--rrd", str(out / "cell.rrd"), "--mjcf", str(out / "mjcf")]) == 0
    return out


def test_reach_json_lists_every_target(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["reach", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    # 8 warehouse targets of 6 cells, the caps support for both arms, the press, the box's 6 slots.
    assert len(results) == 8 * 6 + 2 + 1 + 6
    for result in results:
        assert {"arm", "target", "position_error_mm", "orientation_error_deg", "passed"} <= set(result)
        assert result["passed"] is True


def test_scene_recording_holds_every_geom_at_its_pose(scene_outputs: Path) -> None:
    model = compile_scene()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    translations = {}
    for chunk in rr.chunk.RrdReader(scene_outputs / "cell.rrd").stream():
        batch = chunk.to_record_batch()
        if "Transform3D:translation" in batch.schema.names:
            translations[chunk.entity_path] = np.array(batch.column("Transform3D:translation").to_pylist()[0][0])
    assert set(translations) == {"/" + geom_entity_path(model, g) for g in range(model.ngeom)}
    for name in ("table_top", "caps_support_block", "hand_press_knob", "glasses_1_glass_geom_0"):
        path = f"/cell/{model.body(model.geom(name).bodyid[0]).name}/{name}"
        np.testing.assert_allclose(translations[path], data.geom(name).xpos, atol=1e-5)


def test_reach_table_ends_with_the_count_of_passing_targets(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["reach"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["arm", "target"]
    assert len(lines) == 57 + 2 and lines[-1] == "57/57 targets pass"


def test_scene_mjcf_loads_in_mujoco(scene_outputs: Path) -> None:
    exported = mujoco.MjModel.from_xml_path(str(scene_outputs / "mjcf" / commands.SCENE_MJCF_NAME))
    model = compile_scene()
    assert (exported.nq, exported.nu, exported.ngeom, exported.nkey) == (model.nq, model.nu, model.ngeom, model.nkey)
    np.testing.assert_allclose(exported.key("home").qpos, model.key("home").qpos)


def test_scene_without_an_output_is_a_user_error() -> None:
    with pytest.raises(YumiCellError, match="--rrd"):
        _run(["scene"])


def _broken_layout(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT_LAYOUT.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "layout.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize(("old", "new", "message"), [
    ("column_height = 0.26", "", "hand_press: missing key 'column_height'"),
    ('piece = "glass"', 'piece = "mug"', "warehouses.glasses.piece: no piece named 'mug'"),
    ("grid = [2, 3]", "grid = [2, 2]", "warehouses.small_caps.grid: a warehouse has 6 places"),
    ("grid = [3, 2]                         # slots", "grid = [3, 3]                         # slots",
     "box.grid: the box has 6 places, one per product"),
    ("row_yaws = [-135, 90]", "row_yaws = [90]", "box.row_yaws: expected a list of 2 finite numbers"),
    ('arm = "left", at = [0, 0, 0.075]', 'arm = "middle", at = [0, 0, 0.075]', "box.targets[0].arm"),
    ("[table]", "[table", "TOML"),
    ("[pieces.vortex]", "[pieces.whisk]", "pieces: missing the shaker's vortex"),
])
def test_layout_errors_name_the_file_and_the_element(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = _broken_layout(tmp_path, old, new)
    with pytest.raises(LayoutError) as error:
        load_layout(path)
    assert str(path) in str(error.value) and message in str(error.value)
    assert "\n" not in str(error.value)


def test_a_missing_layout_file_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(YumiCellError, match="cannot be read"):
        _run(["reach", "--layout", str(tmp_path / "nowhere.toml")])


def _refused(path: Path, *parts: str) -> str:
    """The one-line LayoutError of `path`, which names the file and each of `parts`."""
    with pytest.raises(LayoutError) as error:
        load_layout(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and "\n" not in message, message
    for part in parts:
        assert part in message, message
    return message


@pytest.mark.parametrize(("old", "new", "parts"), [
    ("size = [1.20, 1.70, 0.04]", "size = [1.20, 1.70, 0.80]", ["table.size", "top_height"]),
    ("wall = 0.005", "wall = 0.11", ["box.wall", "half"]),
    ("pitch = [0.095, 0.095]", "pitch = [0.1, 0.095]", ["box.pitch", "do not fit inside the walls"]),
])
def test_sizes_that_mujoco_would_reject_are_refused_naming_the_key(tmp_path: Path, old: str, new: str,
                                                                   parts: list[str]) -> None:
    _refused(_broken_layout(tmp_path, old, new), *parts)


def test_a_scene_mujoco_cannot_compile_is_a_layout_error_naming_the_geom() -> None:
    layout = load_layout()
    thick_top = dataclasses.replace(layout, table=dataclasses.replace(layout.table, size=np.array([1.2, 1.7, 0.8])))
    with pytest.raises(LayoutError) as error:
        compile_scene(thick_top)
    assert str(error.value).startswith(f"{DEFAULT_LAYOUT}: ") and "table_leg_1" in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(("old", "new", "key"), [
    ("center = [0.39, -0.18]", "center = [nan, -0.18]", "warehouses.small_caps.center"),
    ("size = [0.10, 0.16, 0.03]", "size = [inf, 0.16, 0.03]", "caps_support.size"),
    ("at = [0, 0, 0.075]", "at = [0, 0, -inf]", "box.targets[0].at"),
])
def test_coordinates_that_are_not_finite_are_refused(tmp_path: Path, old: str, new: str, key: str) -> None:
    _refused(_broken_layout(tmp_path, old, new), key, "finite")


@pytest.mark.parametrize(("old", "new", "parts"), [
    ("center = [0.30, 0.33]", "center = [0.52, 0.30]", ["warehouses.glasses", "warehouses.filters", "overlap"]),
    ("center = [0.15, 0.585]", "center = [0.15, 0.85]", ["box", "table top"]),
    ("base = [0.0, 0.0]", "base = [0.15, 0.0]", ["the robot's base", "overlap"]),
    ("center = [0.40, 0.0]", "center = [0.56, 0.0]", ["caps_support", "warehouses.manuals", "overlap"]),
    ("pitch = [0.09, 0.09]", "pitch = [0.06, 0.09]", ["warehouses.feet.pitch", "foot", "pocket"]),
])
def test_elements_that_overlap_or_leave_the_table_are_refused(tmp_path: Path, old: str, new: str,
                                                              parts: list[str]) -> None:
    _refused(_broken_layout(tmp_path, old, new), *parts)


@pytest.mark.parametrize(("old", "new", "parts"), [
    ("[table]", "[warehouse.x]\npiece = \"glass\"\n\n[table]", ["warehouse: unknown", "warehouses"]),
    ('piece = "glass"', 'piece = "glass"\ncentre = [0.3, 0.3]', ["warehouses.glasses.centre: unknown", "center"]),
    ("at = [0, 0, 0.075], yaw = 60 }", "at = [0, 0, 0.075], yaw = 60, speed = 1 }",
     ["box.targets[0].speed: unknown", "yaw"]),
])
def test_unknown_tables_and_keys_are_refused_naming_the_known_ones(tmp_path: Path, old: str, new: str,
                                                                   parts: list[str]) -> None:
    _refused(_broken_layout(tmp_path, old, new), *parts)


def test_every_arm_has_a_target_at_each_element_it_uses(tmp_path: Path) -> None:
    vortexes = 'pitch = [0.08, 0.08]\ntargets = [{ arm = "right", at = [0, 0, 0], yaw = -30, tool = "vacuum" }]'
    _refused(_broken_layout(tmp_path, vortexes, "pitch = [0.08, 0.08]"), "vortex", "right arm")
    box_target = 'targets = [{ arm = "left", at = [0, 0, 0.075], yaw = 60 }]'
    _refused(_broken_layout(tmp_path, box_target, ""), "box.targets", "left arm")


def test_reach_refuses_a_layout_without_targets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # One-line lists of targets, and lists over several lines.
    without = re.sub(r"^targets = (\[\{.*|\[\n(  .*\n)*\])\n", "", DEFAULT_LAYOUT.read_text(encoding="utf-8"),
                     flags=re.MULTILINE)
    assert not re.search(r"^targets", without, flags=re.MULTILINE)
    path = tmp_path / "layout.toml"
    path.write_text(without, encoding="utf-8")
    assert main(["reach", "--layout", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "target" in err, err
