"""The cell's sub-commands, and the user errors of the cell file and of a product file."""

import argparse
import dataclasses
import json
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

from cell import commands
from cell.layout import LayoutError, default_layout, load_layout
from cell.rerun_scene import geom_entity_path
from cell.scene import compile_scene
from conftest import PRODUCTS
from scheduler.cli import main
from twin.errors import YumiCellError
from twin.products import CELL_FILE

PRODUCT_FOLDER = PRODUCTS / "shaker"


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


def _copy_of(tmp_path: Path, which: str, old: str, new: str) -> tuple[Path, Path]:
    """A copy of the shaker's folder and of the cell file with one edit in `which` ("product" or
    "cell"); returns (product file, cell file)."""
    folder = tmp_path / "shaker"
    shutil.copytree(PRODUCT_FOLDER, folder)
    cell = tmp_path / "cell.toml"
    shutil.copy(CELL_FILE, cell)
    path = folder / "product.toml" if which == "product" else cell
    text = path.read_text(encoding="utf-8")
    assert old in text, old
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return folder / "product.toml", cell


def _refused(files: tuple[Path, Path], which: str, *parts: str) -> str:
    """The one-line LayoutError of the edited file, which names it and each of `parts`."""
    with pytest.raises(LayoutError) as error:
        load_layout(*files)
    message = str(error.value)
    path = files[0] if which == "product" else files[1]
    assert message.startswith(f"{path}: ") and "\n" not in message, message
    for part in parts:
        assert part in message, message
    return message


@pytest.mark.parametrize(("which", "old", "new", "parts"), [
    ("product", "footprint = [0.21, 0.12]", "", ["fixtures.hand_press: missing key 'footprint'"]),
    ("product", 'piece = "glass"', 'piece = "glas"', ["warehouses.glasses.piece: no piece named 'glas'",
                                                       "(nearest: glass)"]),
    ("product", "grid = [2, 3]", "grid = [2, 2.5]", ["warehouses.small_caps.grid", "whole numbers"]),
    ("cell", "grid = [3, 2]", "grid = [0, 2]", ["box.grid", "positive"]),
    ("product", "row_yaws = [-135, 90]", "row_yaws = [90]", ["box.row_yaws: expected a list of 2 finite numbers"]),
    ("product", 'arm = "left", at = [0, 0, 0.13]', 'arm = "middle", at = [0, 0, 0.13]', ["box.targets[0].arm"]),
    ("cell", "[table]", "[table", ["TOML"]),
    ("product", "[pieces.vortex]", "[pieces.whisk]", ["warehouses.vortexes.piece: no piece named 'vortex'"]),
    ("product", 'site = "knob"', 'site = "knop"', ["fixtures.hand_press.targets[0].site", "(nearest: knob)"]),
    ("product", 'mjcf = "hand_press.xml"', 'mjcf = "press.xml"', ["fixtures.hand_press.mjcf", "press.xml"]),
    ("product", 'site = "cup"', 'site = "cups"', ["press_fits[0].site: no site 'cups' on the large_cap"]),
    ("product", 'from = "small_cap.leash_seat"', 'from = "small_cap.lesh_seat"',
     ["tethers[0].from", "no site 'lesh_seat' on the small_cap", "(nearest: leash_seat)"]),
    ("product", 'parent = "glass"\nname = "neck"', 'parent = "glas"\nname = "neck"',
     ["threads[1].parent: no piece named 'glas'"]),
    ("product", 'child = "filter"', 'child = "filter"\nforce_n = 3', ["press_fits[0].force_n: unknown"]),
    ("product", "[warehouses.feet]", "[warehouses.feet]\ngrid = [2, 3]", ["TOML"]),
])
def test_product_and_cell_errors_name_the_file_and_the_element(tmp_path: Path, which: str, old: str, new: str,
                                                               parts: list[str]) -> None:
    _refused(_copy_of(tmp_path, which, old, new), which, *parts)


def test_a_missing_product_file_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(YumiCellError, match="cannot be read"):
        _run(["reach", "--layout", str(tmp_path / "nowhere.toml")])


@pytest.mark.parametrize(("which", "old", "new", "parts"), [
    ("cell", "size = [1.20, 1.70, 0.04]", "size = [1.20, 1.70, 0.80]", ["table.size", "top_height"]),
    ("cell", "wall = 0.005", "wall = 0.11", ["box.wall", "half"]),
    ("cell", "pitch = [0.095, 0.095]", "pitch = [0.1, 0.095]", ["box.pitch", "do not fit inside the walls"]),
    ("product", "segments = 16, mass = 0.050", "segments = 1, mass = 0.050", ["segments", "3 or more"]),
    ("product", "segments = 16, mass = 0.050", "segments = 1e8, mass = 0.050", ["segments", "at most"]),
    ("product", 'mass = 0.025 }]', 'mass = 1e-12 }]', ["pieces.foot.geoms", "at least"]),
    ("product", "[warehouses.feet]", "[warehouses.\"fe.et\"]", ["warehouses.fe.et", "letters, digits and underscores"]),
])
def test_sizes_that_mujoco_would_reject_are_refused_naming_the_key(tmp_path: Path, which: str, old: str, new: str,
                                                                   parts: list[str]) -> None:
    _refused(_copy_of(tmp_path, which, old, new), which, *parts)


def test_a_scene_mujoco_cannot_compile_is_a_layout_error_naming_the_geom() -> None:
    layout = default_layout()
    thick_top = dataclasses.replace(layout, table=dataclasses.replace(layout.table, size=np.array([1.2, 1.7, 0.8])))
    with pytest.raises(LayoutError) as error:
        compile_scene(thick_top)
    assert str(error.value).startswith(f"{CELL_FILE}: ") and "table_leg_1" in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(("which", "old", "new", "key"), [
    ("product", "center = [0.39, -0.18]", "center = [nan, -0.18]", "warehouses.small_caps.center"),
    ("product", "center = [0.40, 0.0]", "center = [inf, 0.0]", "fixtures.caps_support.center"),
    ("product", "at = [0, 0, 0.13]", "at = [0, 0, -inf]", "box.targets[0].at"),
])
def test_coordinates_that_are_not_finite_are_refused(tmp_path: Path, which: str, old: str, new: str, key: str) -> None:
    _refused(_copy_of(tmp_path, which, old, new), which, key, "finite")


@pytest.mark.parametrize(("which", "old", "new", "named", "parts"), [
    ("product", "center = [0.30, 0.33]", "center = [0.52, 0.30]", "product",
     ["warehouses.glasses", "warehouses.filters", "overlap"]),
    ("cell", "center = [0.15, 0.585]", "center = [0.15, 0.85]", "cell", ["box", "table top"]),
    # The robot moved onto a warehouse: the error is the warehouse's, in the product file.
    ("cell", "base = [0.0, 0.0]", "base = [0.15, 0.0]", "product", ["the robot's base", "overlap"]),
    ("product", "center = [0.40, 0.0]", "center = [0.56, 0.0]", "product",
     ["fixtures.caps_support", "warehouses.manuals", "overlap"]),
    ("product", "pitch = [0.09, 0.09]", "pitch = [0.06, 0.09]", "product", ["warehouses.feet.pitch", "foot", "pocket"]),
])
def test_elements_that_overlap_or_leave_the_table_are_refused(tmp_path: Path, which: str, old: str, new: str,
                                                              named: str, parts: list[str]) -> None:
    _refused(_copy_of(tmp_path, which, old, new), named, *parts)


@pytest.mark.parametrize(("which", "old", "new", "parts"), [
    ("cell", "[table]", "[warehouse.x]\npiece = \"glass\"\n\n[table]", ["warehouse: unknown", "human_area"]),
    ("product", "[pieces.glass]", "[warehouse.x]\npiece = \"glass\"\n\n[pieces.glass]",
     ["warehouse: unknown", "warehouses"]),
    ("product", 'piece = "glass"', 'piece = "glass"\ncentre = [0.3, 0.3]', ["warehouses.glasses.centre: unknown",
                                                                           "center"]),
    ("product", "at = [0, 0, 0.13], yaw = 60 }", "at = [0, 0, 0.13], yaw = 60, speed = 1 }",
     ["box.targets[0].speed: unknown", "yaw"]),
])
def test_unknown_tables_and_keys_are_refused_naming_the_known_ones(tmp_path: Path, which: str, old: str, new: str,
                                                                   parts: list[str]) -> None:
    _refused(_copy_of(tmp_path, which, old, new), which, *parts)


def test_reach_refuses_a_layout_without_targets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = _copy_of(tmp_path, "product", "[pieces.glass]", "[pieces.glass]")
    # One-line lists of targets, and lists over several lines.
    without = re.sub(r"^targets = (\[\{.*|\[\n(  .*\n)*\])\n", "", path.read_text(encoding="utf-8"),
                     flags=re.MULTILINE)
    assert not re.search(r"^targets", without, flags=re.MULTILINE)
    path.write_text(without, encoding="utf-8")
    assert main(["reach", "--layout", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "target" in err, err
