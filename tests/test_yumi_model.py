"""The YuMi MJCF against the datasheet and the ABB calibration pose (assets/yumi/README.md)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

YUMI_XML = Path(__file__).resolve().parents[1] / "assets" / "yumi" / "yumi.xml"

# Datasheet ranges (degrees) and speeds (degrees/s) per ABB axis.
DATASHEET_RANGE_DEG = {
    1: (-168.5, 168.5), 2: (-143.5, 43.5), 7: (-168.5, 168.5), 3: (-123.5, 80.0),
    4: (-290.0, 290.0), 5: (-88.0, 138.0), 6: (-229.0, 229.0),
}
DATASHEET_SPEED_DEG = {1: 180.0, 2: 180.0, 7: 180.0, 3: 180.0, 4: 400.0, 5: 400.0, 6: 400.0}
# ABB calibration pose: gripper_r_base (= ABB tool0) in the robot's body frame.
CALC_GRIPPER_R = np.array([-0.0098, -0.1824, 0.1970])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(YUMI_XML))


@pytest.mark.parametrize("side", ["r", "l"])
def test_each_arm_has_seven_hinges_with_datasheet_limits(model: mujoco.MjModel, side: str) -> None:
    for axis, (lower, upper) in DATASHEET_RANGE_DEG.items():
        joint = model.joint(f"yumi_joint_{axis}_{side}")
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.jnt_limited[joint.id]
        np.testing.assert_allclose(np.degrees(joint.range), [lower, upper], atol=0.1)
        speed = model.numeric(f"max_velocity/yumi_joint_{axis}_{side}").data[0]
        assert np.degrees(speed) == pytest.approx(DATASHEET_SPEED_DEG[axis], abs=0.1)
    arm_hinges = [
        model.joint(j).name for j in range(model.njnt)
        if model.joint(j).name.startswith("yumi_joint_") and model.joint(j).name.endswith(f"_{side}")
    ]
    assert len(arm_hinges) == 7


JOINT_ACTUATORS = 16  # then the two vacuum pads


def test_every_joint_has_a_position_actuator(model: mujoco.MjModel) -> None:
    driven = {model.joint(model.actuator_trnid[a, 0]).name for a in range(JOINT_ACTUATORS)}
    expected = {f"yumi_joint_{axis}_{side}" for axis in range(1, 8) for side in "rl"}
    assert driven == expected | {"gripper_r_joint", "gripper_l_joint"}
    for a in range(JOINT_ACTUATORS):
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        np.testing.assert_allclose(model.actuator_ctrlrange[a], model.jnt_range[model.actuator_trnid[a, 0]])


@pytest.mark.parametrize("side", ["r", "l"])
def test_smart_gripper_fingers(model: mujoco.MjModel, side: str) -> None:
    for name in (f"gripper_{side}_joint", f"gripper_{side}_joint_m"):
        joint = model.joint(name)
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
        np.testing.assert_allclose(joint.range, [0.0, 0.025])
    np.testing.assert_allclose(model.actuator(f"gripper_{side}").forcerange, [-20.0, 20.0])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[model.actuator(f"gripper_{side}").id] = 0.02
    mujoco.mj_step(model, data, nstep=1000)
    # The equality makes the second finger follow the driven one.
    assert data.joint(f"gripper_{side}_joint").qpos[0] == pytest.approx(0.02, abs=5e-4)
    assert data.joint(f"gripper_{side}_joint_m").qpos[0] == pytest.approx(0.02, abs=5e-4)


def test_calibration_pose_places_the_grippers_as_abb(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("calc").id)
    mujoco.mj_forward(model, data)
    mirror = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(data.body("gripper_r_base").xpos, CALC_GRIPPER_R, atol=0.002)
    np.testing.assert_allclose(data.body("gripper_l_base").xpos, CALC_GRIPPER_R * mirror, atol=0.002)


def test_total_mass_is_the_datasheet_weight(model: mujoco.MjModel) -> None:
    assert model.body_subtreemass[0] == pytest.approx(38.0, abs=0.5)
    assert (model.body_mass[1:] > 0).all()


@pytest.mark.parametrize("key", ["calc", "home"])
def test_keyframes_are_free_of_contact(model: mujoco.MjModel, key: str) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


@pytest.mark.parametrize("joint", ["yumi_joint_2_r", "yumi_joint_4_l"])
def test_servos_track_a_timed_move_without_overshoot(model: mujoco.MjModel, joint: str) -> None:
    """A 0.5 rad quintic move in 0.6 s: small lag on the way, no overshoot after it, settled at the end."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    actuator = model.actuator(joint).id
    qpos_address = model.jnt_qposadr[model.joint(joint).id]
    start, stroke, duration = data.ctrl[actuator], -0.5, 0.6
    lag, overshoot = 0.0, 0.0
    while data.time < 1.5:
        s = min(data.time / duration, 1.0)
        data.ctrl[actuator] = start + stroke * (10 * s**3 - 15 * s**4 + 6 * s**5)
        mujoco.mj_step(model, data)
        error = (data.qpos[qpos_address] - data.ctrl[actuator]) * np.sign(stroke)
        lag = max(lag, -error)
        if data.time > duration:
            overshoot = max(overshoot, error)
    assert lag < 0.05
    assert overshoot < 1e-4
    assert data.qpos[qpos_address] == pytest.approx(start + stroke, abs=1e-4)


def test_every_servo_is_well_damped(model: mujoco.MjModel) -> None:
    """A small step on each joint actuator settles with under 5 % overshoot (no oscillation)."""
    for actuator in range(JOINT_ACTUATORS):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        joint = model.actuator_trnid[actuator, 0]
        step = 0.002 if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_SLIDE else -0.05
        data.ctrl[actuator] += step
        goal = data.ctrl[actuator]
        overshoot = 0.0
        while data.time < 1.0:
            mujoco.mj_step(model, data)
            overshoot = max(overshoot, (data.qpos[model.jnt_qposadr[joint]] - goal) / step)
        assert overshoot < 0.05, model.actuator(actuator).name
        assert data.qpos[model.jnt_qposadr[joint]] == pytest.approx(goal, abs=1e-5)


# Largest axis-to-TCP distance per axis (m) and the datasheet's TCP limits (assets/yumi/README.md).
TCP_RADIUS_M = {1: 0.658, 2: 0.614, 7: 0.477, 3: 0.447, 4: 0.201, 5: 0.175, 6: 0.050}
TCP_MAX_ACCELERATION = 11.0  # m/s² [DS]
TCP_MAX_JERK = 11.0 / (0.12 - 1.0 / 11.0)  # m/s³: 0 to 1 m/s in 0.12 s at 11 m/s² [DS]


@pytest.mark.parametrize("side", ["r", "l"])
def test_acceleration_and_jerk_limits_follow_the_tcp_limits(model: mujoco.MjModel, side: str) -> None:
    for axis, radius in TCP_RADIUS_M.items():
        joint = f"yumi_joint_{axis}_{side}"
        acceleration = model.numeric(f"max_acceleration/{joint}").data[0]
        jerk = model.numeric(f"max_jerk/{joint}").data[0]
        # Rounded down: at most the derived value, within 1 %.
        assert acceleration * radius <= TCP_MAX_ACCELERATION
        assert acceleration * radius == pytest.approx(TCP_MAX_ACCELERATION, rel=0.01)
        assert jerk * radius <= TCP_MAX_JERK
        assert jerk * radius == pytest.approx(TCP_MAX_JERK, rel=0.01)


@pytest.mark.parametrize("key", ["calc", "home"])
def test_the_tcp_radius_of_the_limits_bounds_the_keyframes(model: mujoco.MjModel, key: str) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    mujoco.mj_forward(model, data)
    for side in "rl":
        tcp = data.site(f"tcp_{side}").xpos
        for axis, radius in TCP_RADIUS_M.items():
            joint = model.joint(f"yumi_joint_{axis}_{side}").id
            offset = tcp - data.xanchor[joint]
            axis_direction = data.xaxis[joint]
            distance = np.linalg.norm(offset - offset.dot(axis_direction) * axis_direction)
            assert distance <= radius, (key, side, axis)


@pytest.mark.parametrize("side", ["r", "l"])
def test_vacuum_pad_beside_the_fingers(model: mujoco.MjModel, side: str) -> None:
    actuator = model.actuator(f"vacuum_{side}")
    assert actuator.id >= JOINT_ACTUATORS
    assert model.actuator_trntype[actuator.id] == mujoco.mjtTrn.mjTRN_BODY
    assert model.body(actuator.trnid[0]).name == f"gripper_{side}_vacuum"
    np.testing.assert_allclose(actuator.ctrlrange, [0.0, 1.0])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    stroke = model.actuator(f"vacuum_{side}_stroke").id
    # Home keeps the cup retracted, 42 mm behind the fingertips; its stroke extends it 8 mm past them.
    for position, depth in ((data.ctrl[stroke], -0.0423), (0.0, 0.0077)):
        data.qpos[model.jnt_qposadr[model.joint(f"gripper_{side}_vacuum_stroke").id]] = position
        mujoco.mj_forward(model, data)
        tcp, pad = data.site(f"tcp_{side}"), data.site(f"vacuum_{side}")
        offset = pad.xmat.reshape(3, 3).T @ (pad.xpos - tcp.xpos)  # in the tool frame
        np.testing.assert_allclose(offset, [0.0, 0.04, depth], atol=1e-4)
        np.testing.assert_allclose(pad.xmat, tcp.xmat, atol=1e-9)  # tool z out of the pad, like the TCP
