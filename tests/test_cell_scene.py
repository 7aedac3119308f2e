"""The composed cell with the shaker: layout on the table, pieces resting in their cells, the robot
holding home."""

import itertools

import mujoco
import numpy as np
import pytest

from cell.layout import ROBOT_FOOTPRINT_OFFSET, ROBOT_FOOTPRINT_SIZE, default_layout, grid_places
from cell.scene import compile_scene

HOLD_SECONDS = 10.0
PAYLOAD_KG = 0.5  # per arm, datasheet


@pytest.fixture(scope="module")
def layout():
    return default_layout()


@pytest.fixture(scope="module")
def model(layout) -> mujoco.MjModel:
    return compile_scene(layout)


@pytest.fixture(scope="module")
def held_home(model: mujoco.MjModel) -> dict[str, object]:
    """Simulate the cell for 10 s with the actuators holding `home`; record the worst deviations."""
    data = mujoco.MjData(model)
    halfway = None
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    tcp_home = {side: data.site(f"tcp_{side}").xpos.copy() for side in "rl"}
    worst_tcp, deepest = 0.0, 0.0
    while data.time < HOLD_SECONDS:
        mujoco.mj_step(model, data)
        worst_tcp = max(worst_tcp, *(np.linalg.norm(data.site(f"tcp_{s}").xpos - p) for s, p in tcp_home.items()))
        if data.ncon:
            deepest = max(deepest, -data.contact.dist[:data.ncon].min())
        if halfway is None and data.time >= HOLD_SECONDS / 2:
            halfway = data.xpos.copy()
    return {"worst_tcp": worst_tcp, "deepest": deepest, "data": data, "halfway_xpos": halfway}


def test_robot_stands_on_the_table(model: mujoco.MjModel, layout) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.body("yumi_body").xpos[2] == pytest.approx(layout.table.top_height)
    top = model.geom("table_top")
    assert data.geom_xpos[top.id][2] + model.geom_size[top.id][2] == pytest.approx(layout.table.top_height)


def test_the_layouts_robot_footprint_is_the_models_base(model: mujoco.MjModel) -> None:
    base = model.geom("base_collision")
    np.testing.assert_allclose(2 * model.geom_size[base.id][:2], ROBOT_FOOTPRINT_SIZE)
    np.testing.assert_allclose(model.geom_pos[base.id][:2], ROBOT_FOOTPRINT_OFFSET)


def test_warehouses_are_on_the_side_of_the_arm_that_uses_them(layout) -> None:
    right = {"small_caps", "large_caps", "vortexes", "feet", "labels"}  # thesis §4.3
    left = {"glasses", "filters"}
    assert right | left | {"manuals", "human_labels"} == set(layout.warehouses)
    for name in right:
        assert layout.warehouses[name].center[1] < 0, name
    for name in left:
        assert layout.warehouses[name].center[1] > 0, name
    assert layout.fixtures["hand_press"].center[1] > 0
    # The second label warehouse is on the human's left (the human faces -x: its left is -y).
    human = layout.warehouses["human_labels"].center
    assert human[1] < 0 and human[0] > layout.human_area_center[0] - layout.human_area_size[0] / 2
    # The caps support stands in front of the robot, between the arms.
    support = layout.fixtures["caps_support"]
    assert support.center[0] > 0 and abs(support.center[1]) < 0.05


def test_the_box_fills_its_far_row_first_beyond_a_leash_from_the_glasses(layout) -> None:
    """Product k goes to slot k: the far row (from the robot's far end) first, then the near row back
    the other way, so a large cap turned on in a glasses cell (its rigid leash reaching 87 mm) never
    meets a shaker boxed before it and the slot beside the hand press, over which the left arm reaches
    the glass under the press, fills last."""
    slots = [np.asarray(xy) for xy in layout.box.slot_centers()]
    far, near = slots[:3], slots[3:]
    assert all(f[1] > n[1] for f in far for n in near)
    assert [s[0] for s in far] == sorted((s[0] for s in far), reverse=True)
    assert [s[0] for s in near] == sorted(s[0] for s in near)
    press = layout.fixtures["hand_press"].center
    assert min(range(3, 6), key=lambda k: np.linalg.norm(slots[k] - press)) == 5
    glasses = layout.warehouses["glasses"]
    cells = [np.asarray(xy) for _, xy in grid_places(glasses.center, glasses.grid, glasses.pitch)]
    leash, cap_radius = 0.087, 0.042
    for k, slot in enumerate(slots, start=1):
        # Products k+1..6 are assembled in glasses cells k+1..6 after product k is boxed.
        for cell in cells[k:]:
            assert np.linalg.norm(slot - cell) > leash + cap_radius, (k, slot, cell)


def test_each_warehouse_holds_six_pieces_within_the_payload(model: mujoco.MjModel, layout) -> None:
    placements = layout.piece_placements()
    for name in layout.warehouses:
        assert sum(p.warehouse == name for p in placements) == 6
    for placement in placements:
        body = model.body(placement.body)
        assert model.jnt_type[body.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
        assert 0 < model.body_subtreemass[body.id] < PAYLOAD_KG
    # Thesis §4.2: the eight pieces of the Domyos shaker 500 ml.
    assert {p.kind.name for p in placements} == {"glass", "foot", "large_cap", "small_cap", "filter", "vortex",
                                                 "manual", "label"}


def _static_bodies(model: mujoco.MjModel) -> list[int]:
    """The cell's elements: bodies on the world (a press's lever and ram belong to the press)."""
    names = ("warehouse_", "caps_support", "hand_press", "box", "yumi_body")
    return [b for b in range(1, model.nbody)
            if model.body_parentid[b] == 0 and model.body(b).name.startswith(names)]


def test_static_elements_do_not_overlap_and_stand_on_the_table(model: mujoco.MjModel, layout) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # The robot's arms are its own business (test_yumi_model); its body is an element here.
    geoms = {b: [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == b and model.geom_contype[g]
                 and (b != model.body("yumi_body").id or model.geom_bodyid[g] == b)]
             for b in _static_bodies(model)}
    fromto = np.zeros(6)
    for a, b in itertools.combinations(geoms, 2):
        gap = min(mujoco.mj_geomDistance(model, data, ga, gb, 0.05, fromto) for ga in geoms[a] for gb in geoms[b])
        assert gap > 0, f"{model.body(a).name} overlaps {model.body(b).name}"
    half = layout.table.size[:2] / 2
    for body, ids in geoms.items():
        for g in ids:
            xy = data.geom_xpos[g][:2]
            assert np.all(np.abs(xy - layout.table.center) < half), model.body(body).name


def test_every_element_is_within_the_human_reach(model: mujoco.MjModel, layout) -> None:
    """Thesis §4.3: the human reaches every element too, from the table's front edge."""
    front_edge = layout.table.center[0] + layout.table.size[0] / 2
    nearest_x = front_edge - layout.human_reach_over_edge
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    points = [p.pos[0] for p in layout.piece_placements()]
    # The human never works in the box; it takes the full box away by its near wall.
    points += [layout.box.center[0] + layout.box.size[0] / 2]
    # Every fixture's sites: where pieces go, and where the press's lever is pushed.
    points += [data.site(f"{name}_{site}").xpos[0] for name, fixture in layout.fixtures.items()
               for site in fixture.site_names]
    assert min(points) >= nearest_x


def test_holding_home_for_ten_seconds(held_home: dict[str, object]) -> None:
    assert held_home["worst_tcp"] < 1e-3
    assert held_home["deepest"] < 1e-3


def test_every_piece_rests_in_its_cell(held_home: dict[str, object], layout) -> None:
    data = held_home["data"]
    for placement in layout.piece_placements():
        body = data.body(placement.body)
        assert np.linalg.norm(body.xpos - placement.pos) < 3e-3, placement.body
        upright = body.xmat.reshape(3, 3)[:, 2]
        assert upright[2] > np.cos(np.radians(2.0)), placement.body
        # At rest: it no longer moves between the middle and the end of the 10 s.
        assert np.linalg.norm(body.xpos - held_home["halfway_xpos"][body.id]) < 5e-4, placement.body
