"""Attachments as data (cell/layout.py, cell/scene.py scene_attachments, cell/assembly.py) on pieces
that are not the shaker's: a plate taking two press-fit children beside its axis, each at its own
site, a nut on a bolt's thread and a tag tethered to the plate, all declared in a product file."""


import mujoco
import numpy as np
import pytest

from cell.assembly import Assembly
from cell.layout import load_layout
from cell.scene import compile_scene, scene_attachments

# Every piece in a one-cell warehouse of its own, clear of the cell's robot and box.
PRODUCT = """
[pieces.plate]
rgba = [0.5, 0.5, 0.5, 1]
geoms = [{ type = "box", size = [0.04, 0.02, 0.005], pos = [0, 0, 0.005], mass = 0.02 }]
sites = [{ name = "a", pos = [-0.025, 0, 0.01] }, { name = "b", pos = [0.025, 0, 0.01] }, { name = "top", pos = [0, 0, 0.01] }]

[pieces.stud]
rgba = [0.8, 0.2, 0.2, 1]
geoms = [{ type = "cylinder", size = [0.004, 0.006], pos = [0, 0, 0.006], mass = 0.004 }]

[pieces.dowel]
rgba = [0.2, 0.2, 0.8, 1]
geoms = [{ type = "cylinder", size = [0.003, 0.006], pos = [0, 0, 0.006], mass = 0.003 }]

[pieces.bolt]
rgba = [0.6, 0.6, 0.6, 1]
geoms = [{ type = "cylinder", size = [0.01, 0.01], pos = [0, 0, 0.01], mass = 0.02 }]

[pieces.nut]
rgba = [0.3, 0.3, 0.3, 1]
geoms = [{ type = "cylinder", size = [0.008, 0.003], pos = [0, 0, 0.003], mass = 0.003 }]

[pieces.tag]
rgba = [0.9, 0.8, 0.1, 1]
geoms = [{ type = "box", size = [0.01, 0.01, 0.001], pos = [0, 0, 0.001], mass = 0.002 }]
sites = [{ name = "eye", pos = [0, 0, 0.002] }]

[warehouses.plates]
piece = "plate"
center = [0.55, -0.55]
grid = [1, 1]
pitch = [0.1, 0.06]

[warehouses.studs]
piece = "stud"
center = [0.7, -0.55]
grid = [1, 1]
pitch = [0.02, 0.02]

[warehouses.dowels]
piece = "dowel"
center = [0.75, -0.55]
grid = [1, 1]
pitch = [0.02, 0.02]

[warehouses.bolts]
piece = "bolt"
center = [0.55, 0.35]
grid = [1, 1]
pitch = [0.03, 0.03]

[warehouses.nuts]
piece = "nut"
center = [0.65, 0.35]
grid = [1, 1]
pitch = [0.03, 0.03]

[warehouses.tags]
piece = "tag"
center = [0.75, 0.35]
grid = [1, 1]
pitch = [0.03, 0.03]

[[press_fits]]
child = "stud"
parent = "plate"
site = "a"
force = 10

[[press_fits]]
child = "dowel"
parent = "plate"
site = "b"
force = 10
position_mm = 1.5

[[threads]]
parent = "bolt"
name = "tip"
pos = [0, 0, 0.02]
inward = -1
pitch = 0.002
turns = 2
child = "nut"
child_face = [0, 0, 0]
child_along = false

[[tethers]]
name = "lanyard"
from = "tag.eye"
to = "plate.top"
force = 5
slack = 0.2
"""
FREE_SPOT = np.array([0.75, 0.0, 0.75])  # on the table, clear of every element


@pytest.fixture(scope="module")
def layout(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("parts") / "product.toml"
    path.write_text(PRODUCT, encoding="utf-8")
    return load_layout(path)


@pytest.fixture()
def cell(layout):
    """A fresh model per test (an Assembly writes into its model), the plate on a free spot."""
    model = compile_scene(layout)
    # Pieces moved here by hand would stay asleep where the scene put them (a sleeping tree keeps its
    # collision boxes); these tests are of the attachments, not of sleep.
    model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    _place(model, data, "plates_1_plate", FREE_SPOT)
    mujoco.mj_forward(model, data)
    return model, data, Assembly(model, scene_attachments(layout))


def _place(model, data, body: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    joint = model.body(body).jntadr[0]
    address, dof = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
    data.qpos[address:address + 7] = [*pos, *quat]
    data.qvel[dof:dof + 6] = 0.0


def _press(model, data, assembly, bodies: list[str], force: float, steps: int = 400) -> None:
    """Push the bodies down, the force rising over the first 100 steps (at once, it would shoot a
    few grams through the plate in one step)."""
    for step in range(steps):
        for body in bodies:
            data.xfrc_applied[model.body(body).id, 2] = -force * min(1.0, step / 100)
        mujoco.mj_step(model, data)
        assembly.update(data)
    data.xfrc_applied[:] = 0.0


def test_two_press_fit_children_beside_the_parents_axis_each_snap_at_its_own_site(cell) -> None:
    model, data, assembly = cell
    a, b = (data.site(f"plates_1_plate_{s}").xpos.copy() for s in ("a", "b"))
    _place(model, data, "studs_1_stud", a)
    _place(model, data, "dowels_1_dowel", b)
    mujoco.mj_forward(model, data)
    _press(model, data, assembly, ["studs_1_stud", "dowels_1_dowel"], force=20.0)
    plate = model.body("plates_1_plate").id
    for child in ("studs_1_stud", "dowels_1_dowel"):
        assert assembly.is_attached(model.body(child).id, plate), child
    assert sorted(e.name for e in assembly.events) == ["fit_dowels_1_dowel_plates_1_plate",
                                                       "fit_studs_1_stud_plates_1_plate"]
    # Welded where they snapped: 25 mm either side of the plate's centre, and they go with it.
    np.testing.assert_allclose(data.body("studs_1_stud").xpos[:2], a[:2], atol=1e-3)
    np.testing.assert_allclose(data.body("dowels_1_dowel").xpos[:2], b[:2], atol=1e-3)
    data.xfrc_applied[plate, 2] = 2.0
    mujoco.mj_step(model, data, nstep=200)
    assert data.body("studs_1_stud").xpos[2] > a[2] + 0.01 and data.body("dowels_1_dowel").xpos[2] > b[2] + 0.01


def test_a_child_on_another_childs_site_or_off_its_own_does_not_snap(cell) -> None:
    model, data, assembly = cell
    b = data.site("plates_1_plate_b").xpos.copy()
    # The stud's fit is at site a: pressed at site b, nothing happens.
    _place(model, data, "studs_1_stud", b)
    # The dowel's fit allows 1.5 mm: 2 mm beside its site, it does not snap either.
    a = data.site("plates_1_plate_a").xpos.copy()
    _place(model, data, "dowels_1_dowel", a + [0.0, 0.002, 0.0])
    mujoco.mj_forward(model, data)
    _press(model, data, assembly, ["studs_1_stud", "dowels_1_dowel"], force=20.0)
    assert assembly.events == []


def test_a_thread_declared_in_data_engages_when_turned_and_screws_home(cell, layout) -> None:
    model, data, assembly = cell
    thread = layout.thread("bolt.tip")
    bolt = model.body("bolts_1_bolt").id
    _place(model, data, "bolts_1_bolt", FREE_SPOT + [0.0, 0.1, 0.0])
    # The nut upright, its bottom face at the thread's start above the bolt's top (its z against the
    # thread's axis, which points down into the bolt), turning in the screwing sense.
    start = FREE_SPOT + [0.0, 0.1, 0.02 + thread.travel]
    _place(model, data, "nuts_1_nut", start)
    nut = model.body("nuts_1_nut").id
    data.qvel[model.jnt_dofadr[model.body(nut).jntadr[0]] + 5] = -3.0
    mujoco.mj_forward(model, data)
    assembly.update(data)
    assert assembly.is_attached(nut, bolt)
    carrier = "bolts_1_bolt_tip"
    for _ in range(3000):
        data.xfrc_applied[nut, 5] = -0.03
        data.xfrc_applied[bolt, 5] = 0.03
        data.xfrc_applied[bolt, 2] = -1.0
        mujoco.mj_step(model, data)
    assert assembly.thread_progress(carrier, data) > 0.9 and assembly.is_home(carrier, data)
    assert data.body("nuts_1_nut").xpos[2] == pytest.approx(FREE_SPOT[2] + 0.02, abs=1e-3)


def test_a_thread_part_way_holds_where_it_was_left_under_a_pull(cell, layout) -> None:
    """Self-locking: a nut screwed part way on, pulled off its bolt with 2 N for 2 s (a product
    hung from its cap, as a box-placing lift does), neither turns back nor slides up the thread."""
    model, data, assembly = cell
    thread = layout.thread("bolt.tip")
    bolt, nut = model.body("bolts_1_bolt").id, model.body("nuts_1_nut").id
    _place(model, data, "bolts_1_bolt", FREE_SPOT + [0.0, 0.1, 0.0])
    _place(model, data, "nuts_1_nut", FREE_SPOT + [0.0, 0.1, 0.02 + thread.travel])
    data.qvel[model.jnt_dofadr[model.body(nut).jntadr[0]] + 5] = -3.0
    mujoco.mj_forward(model, data)
    assembly.update(data)
    carrier = "bolts_1_bolt_tip"
    while assembly.thread_progress(carrier, data) < 0.6:
        data.xfrc_applied[nut, 5], data.xfrc_applied[bolt, 5] = -0.03, 0.03
        data.xfrc_applied[bolt, 2] = -1.0
        mujoco.mj_step(model, data)
        assert data.time < 10.0, "the nut did not screw on"
    data.xfrc_applied[:] = 0.0
    left = assembly.thread_progress(carrier, data)
    for _ in range(1000):
        data.xfrc_applied[nut, 2], data.xfrc_applied[bolt, 2] = 2.0, -2.0
        mujoco.mj_step(model, data)
    # 0.01 of the 4 mm travel: 0.04 mm. A coupling softened by the light turn gave 1.6 mm.
    assert assembly.thread_progress(carrier, data) == pytest.approx(left, abs=0.01)


def test_a_tether_declared_in_data_fixes_when_its_pieces_are_pressed_together(cell) -> None:
    model, data, assembly = cell
    top = data.site("plates_1_plate_top").xpos.copy()
    _place(model, data, "tags_1_tag", top)
    mujoco.mj_forward(model, data)
    tendon = model.tendon("lanyard_tags_1_tag_plates_1_plate").id
    assert model.tendon_range[tendon, 1] == 10.0  # slack until pressed
    _press(model, data, assembly, ["tags_1_tag"], force=2.0, steps=100)
    assert not assembly.events  # 2 N is below the tether's 5 N
    _press(model, data, assembly, ["tags_1_tag"], force=15.0, steps=100)
    tag, plate = model.body("tags_1_tag").id, model.body("plates_1_plate").id
    assert assembly.is_attached(tag, plate) and [e.kind for e in assembly.events] == ["tether"]
    assert model.tendon_range[tendon, 1] == pytest.approx(data.ten_length[tendon] + 0.2, abs=0.01)
    # Tethered, not rigid: the tag is not in the plate's rigid group.
    assert tag in assembly.group(plate) and tag not in assembly.group(plate, tethered=False)
