"""Hostile layouts: every number of a product or cell file bounded, every name one MuJoCo takes, an
MJCF fixture checked before MuJoCo reads it; each refused in one line naming the file, the key and
the bound, before any simulation (issue 21: a table top 1e300 m high crashed MuJoCo)."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cell.layout import LayoutError, load_layout
from cell.scene import compile_scene
from conftest import PRODUCTS
from twin.products import CELL_FILE, known_products

ROOT = Path(__file__).resolve().parents[1]


def _copy_of(tmp_path: Path, which: str, old: str, new: str) -> tuple[Path, Path, Path]:
    """The shaker's folder and the cell file copied, one edit in `which` ("product", "cell" or
    "mjcf": the hand press); returns (product file, cell file, the edited file)."""
    folder = tmp_path / "shaker"
    shutil.copytree(PRODUCTS / "shaker", folder)
    cell = tmp_path / "cell.toml"
    shutil.copy(CELL_FILE, cell)
    edited = {"product": folder / "product.toml", "cell": cell, "mjcf": folder / "hand_press.xml"}[which]
    text = edited.read_text(encoding="utf-8")
    assert old in text, old
    edited.write_text(text.replace(old, new, 1), encoding="utf-8")
    return folder / "product.toml", cell, edited


def _refused(tmp_path: Path, which: str, old: str, new: str, *parts: str) -> str:
    """The one line of the LayoutError: the file at fault (the product file for its fixture's MJCF)
    first, then each of `parts`."""
    product, cell, _ = _copy_of(tmp_path, which, old, new)
    with pytest.raises(LayoutError) as error:
        compile_scene(load_layout(product, cell))
    message = str(error.value)
    assert message.startswith(f"{cell if which == 'cell' else product}: ") and "\n" not in message, message
    for part in parts:
        assert part in message, message
    return message


@pytest.mark.parametrize(("which", "old", "new", "key", "bound"), [
    # Cause 8: each of these compiled, and MuJoCo crashed on the first step.
    ("cell", "top_height = 0.75", "top_height = 1e300", "table.top_height", "at most 3 m"),
    ("cell", "base = [0.0, 0.0]", "base = [0.0, inf]", "robot.base", "at least -3 and at most 3 m"),
    ("product", "center = [0.58, -0.57]", "center = [1e300, -0.57]", "warehouses.feet.center", "at most 3 m"),
    ("product", '{ name = "inside", pos = [0, 0, 0.003] }', '{ name = "inside", pos = [0, 0, 1e300] }',
     "pieces.glass.sites[0].pos", "at least -1 and at most 1 m"),
    ("product", "pos = [0, 0, 0.0125], mass = 0.025", "pos = [0, 0, nan], mass = 0.025",
     "pieces.foot.geoms[0].pos", "finite"),
    ("product", "pos = [0, 0, 0.140]", "pos = [0, 0, -1e300]", "threads[1].pos", "at most 1 m"),
    ("product", "at = [0, 0, -0.0135]", "at = [0, 0, 5]", "warehouses.large_caps.targets[0].at", "at most 1 m"),
])
def test_positions_beyond_the_cell_are_refused(tmp_path: Path, which: str, old: str, new: str, key: str,
                                               bound: str) -> None:
    _refused(tmp_path, which, old, new, f"{key}: expected a", bound)


@pytest.mark.parametrize(("which", "old", "new", "key", "bound"), [
    ("product", "size = [0.040, 0.0125]", "size = [1e300, 0.0125]", "pieces.foot.geoms[0].size", "at most 1 m"),
    ("product", "size = [0.040, 0.0125]", "size = [1e-300, 0.0125]", "pieces.foot.geoms[0].size",
     "at least 0.0001"),
    ("cell", "size = [1.20, 1.70, 0.04]", "size = [1e300, 1e300, 0.04]", "table.size", "at most 6 m"),
    ("cell", "wall = 0.005", "wall = 1e-300", "box.wall", "at least 0.0001"),
    ("cell", "leg_radius = 0.025", "leg_radius = 2", "table.leg_radius", "at most 1 m"),
    ("product", "footprint = [0.21, 0.12]", "footprint = [0.21, 0]", "fixtures.hand_press.footprint", "at least"),
])
def test_sizes_beyond_sub_millimetre_to_the_table_are_refused(tmp_path: Path, which: str, old: str, new: str,
                                                               key: str, bound: str) -> None:
    _refused(tmp_path, which, old, new, key, bound)


@pytest.mark.parametrize(("old", "new", "parts"), [
    ("pos = [0, 0, 0.0125], mass = 0.025", "pos = [0, 0, 0.0125], mass = 1e-12",
     ["pieces.foot.geoms[0].mass", "at least 1e-06 and at most 0.5 kg"]),
    # One geom of a piece as light as 1e-12 kg compiled before: the piece's total was enough.
    ("pos = [0, 0, 0.0015], mass = 0.010", "pos = [0, 0, 0.0015], mass = 1e-12",
     ["pieces.glass.geoms[0].mass", "at least 1e-06"]),
    ("pos = [0, 0, 0.0125], mass = 0.025", "pos = [0, 0, 0.0125], mass = 1e6", ["pieces.foot.geoms[0].mass",
                                                                              "at most 0.5 kg"]),
    # Each geom light enough, the glass (0.495 kg + 0.01 kg) too heavy for an arm.
    ("segments = 16, mass = 0.050", "segments = 16, mass = 0.495",
     ["pieces.glass.geoms", "0.505 kg, more than an arm's 0.5 kg payload"]),
])
def test_masses_beyond_a_milligram_to_the_arms_payload_are_refused(tmp_path: Path, old: str, new: str,
                                                                   parts: list[str]) -> None:
    _refused(tmp_path, "product", old, new, *parts)


@pytest.mark.parametrize("segments", ["1", "0.5", "16.5", "1e8", "1" + "0" * 400, "true", "nan"],
                         ids=["1", "0.5", "16.5", "1e8", "10**400", "true", "nan"])
def test_a_ring_is_built_of_3_to_256_whole_segments(tmp_path: Path, segments: str) -> None:
    _refused(tmp_path, "product", "segments = 16, mass = 0.050", f"segments = {segments}, mass = 0.050",
             "pieces.glass.geoms[1].segments", "whole number of segments, 3 or more and at most 256")


@pytest.mark.parametrize(("old", "new", "key", "bound"), [
    ("site = \"top\"\nforce = 5", "site = \"top\"\nforce = 1e300", "press_fits[3].force", "at most 1000 N"),
    ("site = \"top\"\nforce = 5", "site = \"top\"\nforce = 5\ntilt_deg = 180", "press_fits[3].tilt_deg",
     "at most 90 degrees"),
    ("site = \"top\"\nforce = 5", "site = \"top\"\nforce = 5\nposition_mm = 1e300", "press_fits[3].position_mm",
     "at most 100 mm"),
    ("pitch = 0.003", "pitch = 1e300", "threads[0].pitch", "at most 0.01 m per turn"),
    ("turns = 1.5", "turns = 1e9", "threads[0].turns", "at most 100 turns"),
    ("slack = 0.6", "slack = 1e300", "tethers[0].slack", "at most 6 m"),
    ("yaw = -45 }", "yaw = 1e300 }", "warehouses.small_caps.targets[0].yaw", "at least -360 and at most 360 degrees"),
    ("row_yaws = [-135, 90]", "row_yaws = [-135, inf]", "box.row_yaws", "at most 360 degrees"),
    ("friction = [1.5, 0.05, 0.001]", "friction = [1e300, 0.05, 0.001]", "fixtures.caps_support.geoms[1].friction",
     "at least 1e-05 and at most 10"),
    ("rgba = [0.15, 0.15, 0.17, 1]", "rgba = [0.15, 0.15, 0.17, 2]", "pieces.foot.rgba", "at most 1"),
    ("normal = [0, 0, -1]", "normal = [0, 0, -1e-300]", "pieces.large_cap.sites[2].normal", "at least 0.001 long"),
    ("grid = [2, 3]\npitch = [0.09, 0.09]", "grid = [1000, 1000]\npitch = [0.09, 0.09]", "warehouses.feet.grid",
     "at most 100 each"),
])
def test_forces_threads_angles_colours_and_counts_are_bounded(tmp_path: Path, old: str, new: str, key: str,
                                                              bound: str) -> None:
    _refused(tmp_path, "product", old, new, key, bound)


@pytest.mark.parametrize(("old", "new", "parts"), [
    ('{ name = "leash_seat", pos', '{ name = "top", pos', ["pieces.small_cap.sites[1].name", "a second site"]),
    ("[warehouses.feet]", '[warehouses."fe.et"]', ["warehouses.fe.et", "letters, digits and underscores"]),
    ('{ name = "small_cap_seat", type', '{ name = "large_cap_seat", type',
     ["fixtures.caps_support.geoms[2].name", "a second geom named 'large_cap_seat'"]),
    # A name MuJoCo already has (the cell's table, the robot's base): MuJoCo's refusal, in one line.
    ("[fixtures.caps_support]", "[fixtures.table]", ["scene element table", "repeated name"]),
    ("[fixtures.caps_support]", "[fixtures.yumi_body]", ["scene element yumi_body", "repeated name"]),
])
def test_names_are_valid_and_unique_where_mujoco_needs_it(tmp_path: Path, old: str, new: str,
                                                          parts: list[str]) -> None:
    _refused(tmp_path, "product", old, new, *parts)


@pytest.mark.parametrize(("old", "new", "parts"), [
    ('size="0.105 0.06 0.01"', 'size="1e300 0.06 0.01"', ["<geom> size='1e300 0.06 0.01'", "at most 1 m"]),
    ('size="0.105 0.06 0.01"', 'size="nan 0.06 0.01"', ["<geom> size", "finite"]),
    ('<body name="ram" pos="0 0 0.2">', '<body name="ram" pos="0 0 1e300">', ["<body> pos", "at most 1 m"]),
    ('range="0 0.03"', 'range="0 1e300"', ["<joint> range", "at most 1e+06"]),
    ("<worldbody>", '<include file="other.xml"/><worldbody>', ["<include>", "is not read"]),
    ("<worldbody>", '<asset><mesh name="m" file="../../elsewhere.stl"/></asset><worldbody>',
     ["<mesh> file='../../elsewhere.stl'", "in its product's folder"]),
    ("<worldbody>", '<asset><mesh name="m" file="/etc/hostname"/></asset><worldbody>', ["<mesh> file='/etc/hostname'"]),
    ('<compiler angle="radian"/>', '<compiler angle="radian" meshdir="/"/>', ["<compiler> meshdir='/'"]),
    ('<mujoco model="hand_press">', '<!DOCTYPE mujoco [<!ENTITY name "hand_press">]><mujoco model="&name;">',
     ["declares no DOCTYPE"]),
    ('<site name="bed"', '<site name="b.ed"', ["'b.ed'", "letters, digits and underscores"]),
])
def test_an_mjcf_fixture_is_checked_before_mujoco_reads_it(tmp_path: Path, old: str, new: str,
                                                           parts: list[str]) -> None:
    # Included or not, a file next to the fixture's is never read.
    (tmp_path / "shaker").mkdir()
    (tmp_path / "shaker" / "other.xml").write_text("<mujoco/>", encoding="utf-8")
    message = _refused_mjcf(tmp_path, old, new)
    assert "fixtures.hand_press.mjcf" in message and "hand_press.xml" in message, message
    for part in parts:
        assert part in message, message


def _refused_mjcf(tmp_path: Path, old: str, new: str) -> str:
    folder = tmp_path / "shaker"
    shutil.copytree(PRODUCTS / "shaker", folder, dirs_exist_ok=True)
    press = folder / "hand_press.xml"
    text = press.read_text(encoding="utf-8")
    assert old in text, old
    press.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(LayoutError) as error:
        compile_scene(load_layout(folder / "product.toml"))
    message = str(error.value)
    assert message.startswith(f"{folder / 'product.toml'}: ") and "\n" not in message, message
    return message


def test_a_scene_beyond_the_cell_is_refused_when_compiled() -> None:
    # The last net, for what the files' bounds cannot see: a layout made in code past load_layout.
    layout = load_layout(PRODUCTS / "shaker" / "product.toml")
    sky_high = dataclasses.replace(layout, table=dataclasses.replace(layout.table, top_height=1e300))
    with pytest.raises(LayoutError) as error:
        compile_scene(sky_high)
    assert str(error.value).startswith(f"{CELL_FILE}: scene geom table_"), str(error.value)
    assert "beyond 12 m" in str(error.value)


@pytest.mark.parametrize("product", known_products())
def test_the_bundled_products_are_within_every_bound(product: str) -> None:
    for free_pieces in (True, False):
        assert compile_scene(load_layout(PRODUCTS / product / "product.toml"), free_pieces).nbody > 0


def _scene_command(tmp_path: Path, product: Path, cell: Path) -> subprocess.CompletedProcess:
    """`yumi-cell scene --product <folder> --rrd <tmp>/out/cell.rrd` as the user runs it, in its own
    process (a crash must not take the tests with it), on `cell` as the cell file (the command reads
    the bundled one: set here as a user would edit it)."""
    (tmp_path / "out").mkdir()
    code = (f"import cell.product; cell.product.CELL_FILE = {str(cell)!r}; from scheduler.cli import main; "
            f"raise SystemExit(main(['scene', '--product', {str(product.parent)!r}, '--rrd', "
            f"{str(tmp_path / 'out' / 'cell.rrd')!r}]))")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})


@pytest.mark.parametrize(("which", "old", "new", "error"), [
    # Before: a segmentation fault (exit 139, nothing on stderr), a temporary .rrd file left behind.
    ("cell", "top_height = 0.75", "top_height = 1e300",
     "table.top_height: expected a finite number, at least 0.0001 and at most 3 m, got 1e+300"),
    # Before: a recording of a piece 1e300 m away (overflowed to infinity in rerun's float32).
    ("product", "pos = [0, 0, 0.0125], mass = 0.025", "pos = [0, 0, 1e300], mass = 0.025",
     "pieces.foot.geoms[0].pos: expected a list of 3 finite numbers, each at least -1 and at most 1 m, got "
     "[0, 0, 1e+300]"),
])
def test_the_scene_command_refuses_what_would_crash_mujoco_in_one_line(tmp_path: Path, which: str, old: str,
                                                                       new: str, error: str) -> None:
    product, cell, edited = _copy_of(tmp_path, which, old, new)
    result = _scene_command(tmp_path, product, cell)
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert result.stderr.splitlines() == [f"yumi-cell scene: error: {edited}: {error}"]
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize(("copies", "parts"), [
    ("copies = [0.29, 0.05]", ["fixtures.caps_support.copies", "expected a list of lists of 2 finite numbers"]),
    ("copies = [[0.29, 1e300]]", ["fixtures.caps_support.copies", "expected a list of lists"]),
    # A second caps support where the first stands.
    ("copies = [[0.42, 0.0]]", ["fixtures.caps_support.copies[0]", "(copy 2)", "overlaps fixtures.caps_support"]),
])
def test_a_fixture_copy_off_the_table_or_on_another_element_is_refused(tmp_path: Path, copies: str,
                                                                        parts: list[str]) -> None:
    _refused(tmp_path, "product", "[fixtures.caps_support]\n", f"[fixtures.caps_support]\n{copies}\n", *parts)
