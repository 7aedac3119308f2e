"""The cell's mechanisms on the shaker: press fits, threads, the hand press (cell/assembly.py)."""

import mujoco
import numpy as np
import pytest

from cell.assembly import Assembly
from cell.layout import default_layout
from cell.scene import compile_scene, scene_attachments

FREE_SPOT = np.array([0.75, 0.25, 0.75])  # on the table, clear of every element
FLIPPED = np.array([0.0, 1.0, 0.0, 0.0])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


# The shaker's press fit of the glass into the foot (its product.toml).
SNAP_FORCE_N = 15.0


@pytest.fixture(scope="module")
def layout():
    return default_layout()


@pytest.fixture()
def cell(layout):
    """A fresh model per test: an Assembly writes into its model."""
    model = compile_scene(layout)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    return model, data


def _place(model, data, body: str, pos, quat=UPRIGHT) -> None:
    address = model.jnt_qposadr[model.body(body).jntadr[0]]
    data.qpos[address:address + 7] = [*pos, *quat]


def _equality_violation(model, data, name: str) -> float:
    eq = model.equality(name).id
    rows = [i for i in range(data.nefc) if data.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
            and data.efc_id[i] == eq]
    return float(np.abs(data.efc_pos[rows]).max())


def _press_glass_on_foot(model, data, layout, force: float, offset: float = 0.0, steps: int = 300):
    _place(model, data, "feet_1_foot", FREE_SPOT)
    _place(model, data, "glasses_1_glass", FREE_SPOT + [offset, 0.0, 0.025])
    mujoco.mj_forward(model, data)
    assembly = Assembly(model, scene_attachments(layout))
    glass = model.body("glasses_1_glass").id
    for _ in range(steps):
        data.xfrc_applied[glass, 2] = -force
        mujoco.mj_step(model, data)
        if assembly.update(data):
            break  # the state at the instant it snapped
    return assembly


def test_a_press_fit_snaps_with_force_and_alignment(cell, layout) -> None:
    model, data = cell
    assembly = _press_glass_on_foot(model, data, layout, force=2 * SNAP_FORCE_N)
    assert assembly.is_attached(model.body("glasses_1_glass").id, model.body("feet_1_foot").id)
    assert [e.name for e in assembly.events] == ["fit_glasses_1_glass_feet_1_foot"]
    mujoco.mj_forward(model, data)
    assert _equality_violation(model, data, "fit_glasses_1_glass_feet_1_foot") < 1e-4
    # Snapped: lifting the glass lifts the foot.
    data.xfrc_applied[:] = 0
    data.xfrc_applied[model.body("glasses_1_glass").id, 2] = 5.0
    mujoco.mj_step(model, data, nstep=200)
    assert data.body("feet_1_foot").xpos[2] > FREE_SPOT[2] + 0.01


def test_no_snap_when_the_force_is_low(cell, layout) -> None:
    model, data = cell
    assembly = _press_glass_on_foot(model, data, layout, force=0.3 * SNAP_FORCE_N)
    assert not assembly.is_attached(model.body("glasses_1_glass").id, model.body("feet_1_foot").id) and not assembly.events


def test_no_snap_when_misaligned(cell, layout) -> None:
    model, data = cell
    assembly = _press_glass_on_foot(model, data, layout, force=2 * SNAP_FORCE_N, offset=0.006)
    assert not assembly.events


def test_hand_press_drives_the_ram_and_snaps_the_glass_into_the_foot(cell, layout) -> None:
    model, data = cell
    mujoco.mj_forward(model, data)
    bed = data.site("hand_press_bed").xpos.copy()
    _place(model, data, "feet_1_foot", bed)
    _place(model, data, "glasses_1_glass", bed + [0, 0, 0.025])
    mujoco.mj_forward(model, data)
    ram = model.jnt_qposadr[model.joint("hand_press_ram_slide").id]
    assert data.qpos[ram] == pytest.approx(0.0, abs=1e-3)  # the spring holds the lever up
    assembly = Assembly(model, scene_attachments(layout))
    lever = model.body("hand_press_lever").id
    knob = data.geom("hand_press_knob").xpos.copy()
    for _ in range(500):
        data.qfrc_applied[:] = 0
        mujoco.mj_applyFT(model, data, np.array([0, 0, -30.0]), np.zeros(3), knob, lever, data.qfrc_applied)
        mujoco.mj_step(model, data)
        assembly.update(data)
    assert data.qpos[ram] > 0.005
    assert assembly.is_attached(model.body("glasses_1_glass").id, model.body("feet_1_foot").id)


def test_a_thread_engages_when_turned_and_screws_home(cell, layout) -> None:
    model, data = cell
    # The large cap turned over on a foot (its rim on the foot's top), the small cap held at the
    # spout's start and turned in the screwing sense.
    thread = layout.thread("large_cap.spout")
    _place(model, data, "feet_1_foot", FREE_SPOT)
    cap_origin = FREE_SPOT + [0, 0, 0.025 + 0.009]
    _place(model, data, "large_caps_1_large_cap", cap_origin, FLIPPED)
    start = cap_origin + [0, 0, thread.travel]
    _place(model, data, "small_caps_1_small_cap", start)
    small = model.body("small_caps_1_small_cap").id
    data.qvel[model.jnt_dofadr[model.body(small).jntadr[0]] + 5] = -3.0  # about world -z: screwing in
    mujoco.mj_forward(model, data)
    assembly = Assembly(model, scene_attachments(layout))
    assembly.update(data)
    assert assembly.is_attached(small, model.body("large_caps_1_large_cap").id)
    mujoco.mj_forward(model, data)
    assert _equality_violation(model, data, "screw_small_caps_1_small_cap_large_caps_1_large_cap_spout") < 1e-4
    carrier = "large_caps_1_large_cap_spout"
    # Turn it (30 mN m about world -z: past the thread's self-locking friction of 10 mN m) while
    # the other hand holds the large cap down and still.
    large = model.body("large_caps_1_large_cap").id
    for _ in range(2500):
        data.xfrc_applied[small, 5] = -0.03
        data.xfrc_applied[large, 5] = 0.03
        data.xfrc_applied[large, 2] = -1.0
        mujoco.mj_step(model, data)
    assert assembly.thread_progress(carrier, data) > 0.97
    assert data.body("small_caps_1_small_cap").xpos[2] == pytest.approx(start[2] - thread.travel, abs=5e-4)
