"""The control period (issue 18): several physics steps per control tick, and the checks that must
see every one of them read from MuJoCo's sensor histories, not from the tick's last step."""

import mink
import mujoco
import numpy as np
import pytest

from cell.motion import MotionError, control_period
from cell.product import load_product
from cell.simulation import CellSim


@pytest.fixture(scope="module")
def cell() -> CellSim:
    product = load_product(None)
    return CellSim(product.layout, product.agents)


def _graze(cell: CellSim, geom: int, piece: int, side: np.ndarray, speed: float = 2.0) -> None:
    """Put `piece` 0.5 mm into `geom` on its `side` (a direction from it), flying off at `speed`
    (m/s; into it where negative) along the line of their nearest points: at 2 m/s the first physics
    step of the next tick sees the contact, by the second they are 3.5 mm apart."""
    model, data = cell.model, cell.data
    address = model.jnt_qposadr[model.body_jntadr[piece]]
    dof = model.jnt_dofadr[model.body_jntadr[piece]]
    data.qpos[address:address + 3] = data.geom_xpos[geom] + 0.1 * side
    cell.forward()
    nearest = []
    for own in np.flatnonzero((model.geom_bodyid == piece) & (model.geom_contype != 0)):
        fromto = np.zeros(6)
        nearest.append((mujoco.mj_geomDistance(model, data, geom, int(own), 0.2, fromto), fromto))
    gap, fromto = min(nearest, key=lambda n: n[0])
    away = (fromto[3:] - fromto[:3]) / gap
    data.qpos[address:address + 3] -= (gap + 5e-4) * away
    data.qvel[dof:dof + 3] = speed * away
    cell.forward()


def _graze_finger(cell: CellSim, side: str) -> int:
    """A warehouse piece grazing the outer face of the arm's finger for one physics step (`_graze`)."""
    cell.reset()
    piece = cell.piece_bodies()[0]
    finger, other = cell.arms[side].finger_geoms
    outwards = cell.data.geom_xpos[finger] - cell.data.geom_xpos[other]
    _graze(cell, finger, piece, outwards / np.linalg.norm(outwards))
    return piece


def test_the_period_is_the_cell_file_s(cell: CellSim) -> None:
    """assets/cell/cell.toml's [control] substeps: one step of the cell is that many of MuJoCo's."""
    before = cell.data.time
    cell.step()
    assert cell.layout.control_substeps == 2
    assert cell.data.time - before == pytest.approx(2 * cell.model.opt.timestep)
    assert control_period(cell.model) == pytest.approx(cell.control_dt)


def test_a_contact_of_one_physics_step_is_caught(cell: CellSim) -> None:
    piece = _graze_finger(cell, "right")
    cell.watch("right", set())
    cell.step()
    # The tick's last step no longer shows it: a check on the end state alone would miss it.
    assert not any(other == piece for _, other in cell.contacts_with(cell.arms["right"].bodies))
    assert cell.touched_outside("right")
    assert not cell.touched_outside("left")
    assert cell.watch_alarm()  # the executor's test of both arms at once sees it too


def test_a_contact_with_an_allowed_body_is_no_failure(cell: CellSim) -> None:
    piece = _graze_finger(cell, "right")
    cell.watch("right", {piece})
    cell.step()
    assert not cell.touched_outside("right")
    assert not cell.watch_alarm()


def test_the_attachments_see_the_largest_force_of_the_period(cell: CellSim) -> None:
    """A fit's pair sensor reports each physics step's summed normal force: the assembly's force of
    a tick is the largest of its steps (as mj_contactForce gives them, stepping one at a time), not
    its last step's. The child strikes its parent at 0.5 m/s: the impact's force peaks and falls."""
    cell.reset()
    model, data = cell.model, cell.data
    fit = cell.assembly._fits[0]
    parent_geom = int(np.flatnonzero((model.geom_bodyid == fit.parent) & (model.geom_contype != 0))[0])
    _graze(cell, parent_geom, fit.child, np.array([0.0, 0.0, 1.0]), speed=-0.5)
    pair = {fit.child, fit.parent}
    one_by_one, wrench = mujoco.MjData(model), np.zeros(6)
    mujoco.mj_copyData(one_by_one, model, data)
    per_step = []
    for _ in range(cell.control_substeps):
        mujoco.mj_step(model, one_by_one)
        total = 0.0
        for index in range(one_by_one.ncon):
            if set(model.geom_bodyid[one_by_one.contact.geom[index]]) == pair:
                mujoco.mj_contactForce(model, one_by_one, index, wrench)
                total += wrench[0]
        per_step.append(total)
    mujoco.mj_step(model, data, cell.control_substeps)
    sensed = cell.assembly._contact_forces(data)[(min(pair), max(pair))]
    assert sensed == pytest.approx(max(per_step))
    assert max(per_step) > per_step[-1] + 1.0


def test_the_joint_limit_check_sees_every_step(cell: CellSim) -> None:
    cell.reset()
    arm = cell.arms["left"]
    cell.step()
    assert cell.joint_limit_violation("left") == 0.0
    assert not cell.watch_alarm()
    # A history sample past the upper limit of the first joint, as a physics step would have left it.
    sensor = cell.model.sensor("watch_left_q0").id
    start = cell.model.sensor_historyadr[sensor] + 2 + cell.model.sensor_history[sensor, 0]
    cell.data.history[start] = arm.joint_range[0, 1] + 0.05
    assert cell.joint_limit_violation("left") == pytest.approx(0.05)
    assert cell.watch_alarm()
    cell.data.history[start] = arm.joint_range[0, 0] - 0.03  # and one past the lower limit
    assert cell.joint_limit_violation("left") == pytest.approx(0.03)
    assert cell.watch_alarm()
    assert np.all(cell.data.qpos[arm.qpos_adr] <= arm.joint_range[:, 1])


def test_a_repeated_pose_solve_is_not_solved_again(cell: CellSim, monkeypatch: pytest.MonkeyPatch) -> None:
    """ArmIK keeps its pose solutions and failures by their inputs: a repeat gives the same joints
    (or the same failure) without a single mink iteration."""
    cell.reset()
    seed = cell.data.qpos.copy()
    position, rotation = cell.arms["right"].site_pose(cell.data, cell.arms["right"].tcp_site)
    goal = position + [0.0, 0.0, -0.02]
    first = cell.ik.solve_pose(seed, "right", goal, rotation)
    iterations = []
    solve_ik = mink.solve_ik
    monkeypatch.setattr(mink, "solve_ik", lambda *a, **k: iterations.append(1) or solve_ik(*a, **k))
    again = cell.ik.solve_pose(seed, "right", goal, rotation)
    assert np.array_equal(first, again) and not iterations
    again[0] += 1.0  # the caller's copy: the kept solution stays as solved
    assert np.array_equal(cell.ik.solve_pose(seed, "right", goal, rotation), first)
    far = position + [2.0, 0.0, 0.0]
    with pytest.raises(MotionError):
        cell.ik.solve_pose(seed, "right", far, rotation)
    spent = len(iterations)
    with pytest.raises(MotionError, match="no IK solution"):
        cell.ik.solve_pose(seed, "right", far, rotation)
    assert spent > 0 and len(iterations) == spent


def test_a_pose_solve_ends_when_its_posture_phase_stands_still(cell: CellSim, monkeypatch: pytest.MonkeyPatch) -> None:
    """The posture task's phase ends once its step is nil, not after half the solve's iterations:
    the pose is then polished alone to the tolerance. (A far pose out of reach creeps on and is
    refused after every iteration.)"""
    from cell.motion import IK_POSE_ITERATIONS, IK_POSITION_TOLERANCE_M

    cell.reset()
    seed = cell.data.qpos.copy()
    arm = cell.arms["right"]
    position, rotation = arm.site_pose(cell.data, arm.tcp_site)
    iterations = []
    solve_ik = mink.solve_ik
    monkeypatch.setattr(mink, "solve_ik", lambda *a, **k: iterations.append(1) or solve_ik(*a, **k))
    goal = position + [0.05, -0.03, -0.04]
    q = cell.ik.solve_pose(seed, "right", goal, rotation)
    assert 0 < len(iterations) < IK_POSE_ITERATIONS // 2
    solved = seed.copy()
    solved[arm.qpos_adr] = q
    reached, _ = cell.ik.tcp_pose(solved, "right")
    assert np.linalg.norm(reached - goal) < 10 * IK_POSITION_TOLERANCE_M


@pytest.mark.parametrize("substeps", ["0", "51", "1.5", "nan"])
def test_a_control_period_out_of_its_bound_is_refused(tmp_path, substeps: str) -> None:
    from cell.layout import LayoutError, load_layout
    from twin.products import CELL_FILE, product_files

    cell_file = tmp_path / "cell.toml"
    cell_file.write_text(CELL_FILE.read_text().replace("substeps = 2", f"substeps = {substeps}"))
    with pytest.raises(LayoutError, match=r"control.substeps: expected a whole number of physics steps, 1 or more and at most 50"):
        load_layout(product_files(None).layout, cell_file)


def test_a_contact_in_a_planned_stretch_is_caught(cell: CellSim) -> None:
    """Ticks that every skill planned ahead are stepped without the skills; a piece grazing the
    finger for one physics step in one of them still fails the arm there, as a tick run one by one
    does."""
    from cell.ahead import Driven
    from cell.controllers import hold_for
    from cell.executor import Execution, _run_planned, _watch

    cell.reset()
    arm = cell.arms["right"]
    arm.q_ref = cell.home_q("right")
    execution = Execution("YuMiR", "Hold", 1, cell.data.time)
    active = {"YuMiR": (execution, Driven(hold_for(arm, cell.data, 0.2)), 0)}
    watched = {"YuMiR": (arm.bodies, set())}
    cell.watch("right", set())
    active["YuMiR"][1].tick(cell.data)
    cell.step()
    assert not _watch(cell, active, watched, 60.0) and active["YuMiR"][1].planned > 10
    piece = cell.piece_bodies()[0]
    finger, other = arm.finger_geoms
    outwards = cell.data.geom_xpos[finger] - cell.data.geom_xpos[other]
    _graze(cell, finger, piece, outwards / np.linalg.norm(outwards))
    started = cell.data.time
    assert _run_planned(cell, active, watched, 60.0)
    assert execution.cause == "collision" and "YuMiR" not in active
    assert execution.end == pytest.approx(started + cell.control_dt)


def test_the_planned_stretch_stops_where_an_attachment_could_switch_on(cell: CellSim) -> None:
    """`may_switch`, the planned stretch's test for the attachments: a fit's pieces touching in a
    step of the period while the fit is off; not once it is on (assembled pieces touch at every
    tick), nor with nothing touching."""
    cell.reset()
    model, data = cell.model, cell.data
    cell.step()
    assert not cell.assembly.may_switch(data)
    fit = cell.assembly._fits[0]
    parent_geom = int(np.flatnonzero((model.geom_bodyid == fit.parent) & (model.geom_contype != 0))[0])
    _graze(cell, parent_geom, fit.child, np.array([0.0, 0.0, 1.0]))
    saved = cell.save()
    cell.step()
    assert cell.assembly.may_switch(data)
    cell.restore(saved)
    cell.assembly.attach(data, fit.child, fit.parent)
    cell.step()
    assert not cell.assembly.may_switch(data)
