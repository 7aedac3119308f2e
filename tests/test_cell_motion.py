"""Motion (issue 8): ruckig-timed joint moves and TCP lines, tracked on the cell's position actuators."""

import mujoco
import numpy as np
import pytest

from cell.layout import default_layout
from cell.motion import (
    TCP_MAX_ACCELERATION,
    TCP_MAX_JERK,
    TCP_MAX_VELOCITY,
    ArmIK,
    JointTrajectory,
    MotionError,
    TrajectoryTracker,
    arm_actuators,
    arm_limits,
    arm_qpos_addresses,
    plan_joint_move,
    plan_tcp_line,
    run_trajectory,
)
from cell.reach import ReachSolver, arm_joint_names
from cell.scene import compile_scene

ARM = "right"
APPROACH_HEIGHT_M = 0.05  # above the grasp point of small-caps cell 1
LINE_LENGTH_M = 0.10


@pytest.fixture(scope="module")
def layout():
    return default_layout()


@pytest.fixture(scope="module")
def ik(layout) -> ArmIK:
    return ArmIK(compile_scene(layout, free_pieces=False))


@pytest.fixture(scope="module")
def sim(layout) -> mujoco.MjModel:
    return compile_scene(layout)


@pytest.fixture(scope="module")
def small_cap_1(layout):
    return next(t for t in ReachSolver(layout).targets() if t.arm == ARM and t.name == "small_caps[1]")


@pytest.fixture(scope="module")
def above_small_cap(ik: ArmIK, sim: mujoco.MjModel, small_cap_1) -> tuple[np.ndarray, np.ndarray]:
    """The TCP goal above small-caps cell 1 and the right arm's joints there."""
    goal = small_cap_1.position + np.array([0.0, 0.0, APPROACH_HEIGHT_M])
    return goal, ik.solve_pose(sim.key("home").qpos, ARM, goal, small_cap_1.rotation)


@pytest.fixture(scope="module")
def ptp(sim: mujoco.MjModel, above_small_cap) -> JointTrajectory:
    home = sim.key("home").qpos[arm_qpos_addresses(sim, ARM)]
    return plan_joint_move(home, above_small_cap[1], arm_limits(sim, ARM))


def _at_home(sim: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(sim)
    mujoco.mj_resetDataKeyframe(sim, data, sim.key("home").id)
    return data


def _track(sim: mujoco.MjModel, data: mujoco.MjData, trajectory: JointTrajectory,
           feed_forward: bool = True) -> tuple[float, np.ndarray]:
    """Step through the trajectory; max joint tracking error (rad) and the TCP after every step."""
    tracker = TrajectoryTracker(sim, ARM, trajectory, data.time, feed_forward=feed_forward)
    addresses = arm_qpos_addresses(sim, ARM)
    error, tcp = 0.0, []
    while not tracker.finished(data.time):
        tracker.apply(data)
        mujoco.mj_step(sim, data)
        error = max(error, float(np.abs(data.qpos[addresses] - tracker.reference(data.time)[0]).max()))
        tcp.append(data.site("tcp_r").xpos.copy())
    return error, np.array(tcp)


def test_arm_limits_are_the_model_numerics_in_chain_order(sim: mujoco.MjModel) -> None:
    limits = arm_limits(sim, "left")
    names = arm_joint_names("left")
    assert names[2] == "yumi_joint_7_l"
    for k, name in enumerate(names):
        # A joint's speed: the datasheet's, or lower where it alone would move the TCP past 1.5 m/s.
        reach = TCP_MAX_ACCELERATION / sim.numeric(f"max_acceleration/{name}").data[0]
        assert limits.velocity[k] == pytest.approx(min(sim.numeric(f"max_velocity/{name}").data[0],
                                                       TCP_MAX_VELOCITY / reach))
        assert limits.acceleration[k] == sim.numeric(f"max_acceleration/{name}").data[0]
        assert limits.jerk[k] == sim.numeric(f"max_jerk/{name}").data[0]


def test_tcp_limits_are_the_datasheet_numbers() -> None:
    assert (TCP_MAX_VELOCITY, TCP_MAX_ACCELERATION) == (1.5, 11.0)
    # 0 to 1 m/s in 0.12 s with an 11 m/s² limit.
    assert 1.0 / TCP_MAX_ACCELERATION + TCP_MAX_ACCELERATION / TCP_MAX_JERK == pytest.approx(0.12)
    assert TCP_MAX_JERK == pytest.approx(378.1, abs=0.1)


def test_a_joint_move_reaches_its_goal_through_the_actuators(sim, ptp, above_small_cap) -> None:
    data = _at_home(sim)
    took = run_trajectory(sim, data, ARM, ptp)
    assert np.linalg.norm(data.site("tcp_r").xpos - above_small_cap[0]) < 1e-3
    assert ptp.duration <= took < ptp.duration + 0.1


def test_a_joint_move_keeps_every_joint_within_its_limits(sim, ptp) -> None:
    limits = arm_limits(sim, ARM)
    dt = 1e-3
    times = np.arange(0.0, ptp.duration + dt, dt)
    qd = np.array([ptp.sample(t)[1] for t in times])
    assert (np.abs(qd) <= limits.velocity * (1 + 1e-9)).all()
    qdd = np.diff(qd, axis=0) / dt
    assert (np.abs(qdd) <= limits.acceleration * 1.01).all()


def test_a_joint_move_is_time_synchronised(sim, ptp) -> None:
    """Every joint that moves is still moving at 90 % of the duration and arrives at the end."""
    q_start, q_end = ptp.sample(0.0)[0], ptp.sample(ptp.duration)[0]
    stroke = q_end - q_start
    moving = np.abs(stroke) > 1e-3
    assert moving.sum() >= 5
    q_late = ptp.sample(0.9 * ptp.duration)[0]
    assert (np.abs(q_end - q_late)[moving] > 1e-4 * np.abs(stroke)[moving]).all()
    np.testing.assert_allclose(ptp.sample(ptp.duration + 1.0)[0], q_end)
    np.testing.assert_allclose(ptp.sample(ptp.duration)[1], 0.0, atol=1e-9)


def test_velocity_feed_forward_cuts_the_tracking_error(sim, ptp) -> None:
    """home -> above small-caps cell 1 (0.43 s): max joint error 0.117 rad without feed-forward, 0.013 rad with.

    What remains with feed-forward is the acceleration lag, largest on axis 6 (2.1 rad at 220 rad/s²).
    """
    without, _ = _track(sim, _at_home(sim), ptp, feed_forward=False)
    with_feed_forward, _ = _track(sim, _at_home(sim), ptp)
    assert with_feed_forward < 0.2 * without
    assert with_feed_forward < 0.02


@pytest.fixture(scope="module")
def line_start(sim: mujoco.MjModel, ik: ArmIK, small_cap_1) -> np.ndarray:
    """The cell at rest with the right TCP 150 mm above small-caps cell 1, tool down."""
    top = small_cap_1.position + np.array([0.0, 0.0, APPROACH_HEIGHT_M + LINE_LENGTH_M])
    qpos = sim.key("home").qpos.copy()
    qpos[arm_qpos_addresses(sim, ARM)] = ik.solve_pose(qpos, ARM, top, small_cap_1.rotation)
    return qpos


def test_a_line_down_stays_on_the_line_below_the_tcp_speed_limit(sim, ik, line_start) -> None:
    data = _at_home(sim)
    data.qpos[:] = line_start
    data.ctrl[arm_actuators(sim, ARM)] = line_start[arm_qpos_addresses(sim, ARM)]
    mujoco.mj_forward(sim, data)
    start = data.site("tcp_r").xpos.copy()
    goal = start - np.array([0.0, 0.0, LINE_LENGTH_M])
    line = plan_tcp_line(ik, line_start, ARM, goal)
    _, tcp = _track(sim, data, line)
    direction = (goal - start) / LINE_LENGTH_M
    offsets = tcp - start
    off_line = np.linalg.norm(offsets - np.outer(offsets @ direction, direction), axis=1)
    assert off_line.max() < 1e-3
    speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / sim.opt.timestep
    assert speed.max() <= TCP_MAX_VELOCITY
    assert np.linalg.norm(tcp[-1] - goal) < 1e-3
    # Slowed for the joints: the path's joint speeds stay within their limits.
    qd = np.array([line.sample(t)[1] for t in np.linspace(0.0, line.duration, 200)])
    assert (np.abs(qd) <= arm_limits(sim, ARM).velocity).all()


def test_a_line_out_of_reach_raises(ik: ArmIK, line_start) -> None:
    start, _ = ik.tcp_pose(line_start, ARM)
    with pytest.raises(MotionError, match=r"right arm: line .* fails at waypoint"):
        plan_tcp_line(ik, line_start, ARM, start + np.array([1.0, 0.0, 0.0]))


def test_an_unreachable_pose_raises(ik: ArmIK, sim: mujoco.MjModel) -> None:
    with pytest.raises(MotionError, match="right arm: no IK solution"):
        ik.solve_pose(sim.key("home").qpos, ARM, np.array([1.2, -0.6, 0.85]), np.diag([1.0, -1.0, -1.0]))


def test_ruckig_failures_raise_a_motion_error(sim: mujoco.MjModel) -> None:
    limits = arm_limits(sim, ARM)
    broken = type(limits)(-limits.velocity, limits.acceleration, limits.jerk)
    with pytest.raises(MotionError, match="joint move"):
        plan_joint_move(np.zeros(7), np.ones(7), broken)


def test_a_stretch_sampled_at_once_gives_the_numbers_sampled_tick_by_tick(sim, ik, ptp, line_start) -> None:
    """What a planned stretch writes (`sample_many`, at the tick times the physics reaches) is what a
    controller run every tick would write (`sample`), to the last bit: a joint move and a line."""
    line = plan_tcp_line(ik, line_start, ARM, ik.tcp_pose(line_start, ARM)[0] - [0.0, 0.0, LINE_LENGTH_M])
    for trajectory in (ptp, line):
        times = np.linspace(-0.01, trajectory.duration + 0.01, 257)
        q, qd = trajectory.sample_many(times)
        for k, t in enumerate(times):
            one_q, one_qd = trajectory.sample(t)
            assert np.array_equal(q[k], one_q) and np.array_equal(qd[k], one_qd)
