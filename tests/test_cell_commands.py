"""The cell's sub-commands and the layout file's user errors."""

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

from cell import commands
from cell.layout import DEFAULT_LAYOUT, LayoutError, load_layout
from cell.rerun_scene import geom_entity_path
from cell.scene import compile_scene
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
    assert len(results) == 52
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
    assert len(lines) == 52 + 2 and lines[-1] == "52/52 targets pass"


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
    ("grid = [2, 3]", "grid = [2, 2]", "warehouses.small_caps.grid: a warehouse has 6 cells"),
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
