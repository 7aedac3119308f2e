"""Motion of one arm: timed joint trajectories and their tracking on the position actuators.

mink gives geometry only (where the joints must be); the timing comes from ruckig, jerk-limited as
an ABB controller times MoveJ and MoveL (shared/design.md). A point-to-point move is timed in joint
space against the joint limits stored in the model; a straight TCP line is solved by IK at
waypoints and timed along its arc length against the datasheet's TCP limits, slowed where a joint
would exceed its own. Tracking writes set points for the current simulated time and never steps:
the caller steps, so that several skills can share one physics step.
"""

import bisect
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property

import mink
import mujoco
import numpy as np
import ruckig

from cell.reach import LIMIT_MARGIN_RAD, arm_joint_names, converge, freeze_all_but_arm, tcp_frame_task, tcp_site

# ABB IRB 14000 datasheet, reproduced in the thesis (§4.1 and appendix).
TCP_MAX_VELOCITY = 1.5  # m/s
TCP_MAX_ACCELERATION = 11.0  # m/s²
TCP_RAMP_TIME = 0.12  # s from 0 to 1 m/s
# A jerk-limited ramp to v at acceleration limit a takes v/a + a/J: 1/11 + 11/J = 0.12 s, J ≈ 378 m/s³.
TCP_MAX_JERK = TCP_MAX_ACCELERATION / (TCP_RAMP_TIME - 1.0 / TCP_MAX_ACCELERATION)

# Pose solutions kept per ArmIK (a solve is a pure function of its seed and goal; 15 % of a
# calibration's pose solves repeat one before it: the same goal from the same joints, issue 18).
IK_CACHE_SIZE = 4096
# IK (cell.reach.converge): iterations for a pose, and for each waypoint of a line (seeded close).
IK_POSE_ITERATIONS = 300
IK_WAYPOINT_ITERATIONS = 50
# Tight tolerances keep the waypoints smooth enough to differentiate along the path.
IK_POSITION_TOLERANCE_M = 1e-6
IK_ORIENTATION_TOLERANCE_RAD = 1e-5
# A pose or waypoint further than this from its target fails (issue 4's criteria).
MAX_POSITION_ERROR_M = 1e-3
MAX_ORIENTATION_ERROR_RAD = np.radians(1.0)
# Waypoint spacing along a line, and the shortest line (a pure reorientation is a joint move).
LINE_STEP_M = 0.005
MIN_LINE_LENGTH_M = 1e-3
# The curvature term q''·ṡ² of a joint's acceleration along a path may use this share of its limit.
CURVATURE_SHARE = 0.5
# run_trajectory: after the end the TCP must come within this of its goal, in at most this time.
SETTLE_TOLERANCE_M = 5e-4
SETTLE_TIMEOUT_S = 0.1
# The model's numeric that holds the physics steps of one control period (CellSim writes it).
CONTROL_SUBSTEPS_NUMERIC = "control_substeps"


class MotionError(Exception):
    """A motion that cannot be planned or executed."""


@dataclass(frozen=True)
class JointLimits:
    """Limits of an arm's seven joints in chain order: rad/s, rad/s², rad/s³."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


def control_substeps(model: mujoco.MjModel) -> int:
    """Physics steps per control tick: the model's numeric (one where the model has none: a model
    stepped one physics step per tick)."""
    numeric = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, CONTROL_SUBSTEPS_NUMERIC)
    return int(model.numeric_data[model.numeric_adr[numeric]]) if numeric >= 0 else 1


def control_period(model: mujoco.MjModel) -> float:
    """Simulated seconds between two control ticks: the control substeps times the timestep."""
    return float(control_substeps(model)) * model.opt.timestep


def tick_times(model: mujoco.MjModel, data: mujoco.MjData) -> Iterator[float]:
    """data.time at this control tick and each one after, as the physics will reach them (each of a
    tick's steps adds the timestep): the same numbers a controller run at every tick reads, so that
    commands planned ahead are the ones it would have written."""
    time, timestep, substeps = data.time, model.opt.timestep, control_substeps(model)
    while True:
        yield time
        for _ in range(substeps):
            time += timestep


def arm_limits(model: mujoco.MjModel, arm: str) -> JointLimits:
    """The arm's limits from the model's numerics max_velocity/, max_acceleration/, max_jerk/<joint>.

    The joint speeds are lowered where one joint alone would move the TCP faster than the datasheet's
    1.5 m/s: the acceleration limit is 11 m/s² over the joint's largest reach r to the TCP
    (assets/yumi/README.md), so that speed is 1.5 m/s / r = 1.5 · a_max / 11.
    """

    def read(kind: str) -> np.ndarray:
        return np.array([model.numeric(f"{kind}/{name}").data[0] for name in arm_joint_names(arm)])

    acceleration = read("max_acceleration")
    velocity = np.minimum(read("max_velocity"), TCP_MAX_VELOCITY * acceleration / TCP_MAX_ACCELERATION)
    return JointLimits(velocity, acceleration, read("max_jerk"))


def arm_qpos_addresses(model: mujoco.MjModel, arm: str) -> np.ndarray:
    return np.array([model.jnt_qposadr[model.joint(name).id] for name in arm_joint_names(arm)])


def arm_actuators(model: mujoco.MjModel, arm: str) -> np.ndarray:
    """Ids of the actuators that drive the arm's seven joints, in chain order."""
    by_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)
                if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
    return np.array([by_joint[model.joint(name).id] for name in arm_joint_names(arm)])


def _rest_to_rest_profile(start: np.ndarray, goal: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray,
                          jerk: np.ndarray, what: str) -> ruckig.Trajectory:
    """Time-synchronised jerk-limited profile from rest to rest (ruckig, offline)."""
    dofs = len(start)
    inp = ruckig.InputParameter(dofs)
    inp.current_position, inp.target_position = list(start), list(goal)
    inp.current_velocity = inp.current_acceleration = [0.0] * dofs
    inp.target_velocity = inp.target_acceleration = [0.0] * dofs
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(velocity), list(acceleration), list(jerk)
    inp.synchronization = ruckig.Synchronization.Time
    profile = ruckig.Trajectory(dofs)
    try:
        result = ruckig.Ruckig(dofs).calculate(inp, profile)
    except ruckig.RuckigError as error:
        raise MotionError(f"{what}: ruckig rejected the input: {error}".strip()) from error
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise MotionError(f"{what}: ruckig failed with {result}")
    return profile


@dataclass(frozen=True)
class JointPath:
    """Joint positions at waypoints along a path parameter s, interpolated linearly in s."""

    s: np.ndarray  # (n,) increasing
    q: np.ndarray  # (n, 7)

    @cached_property
    def slopes(self) -> np.ndarray:
        """dq/ds of each segment, (n - 1, 7)."""
        return np.diff(self.q, axis=0) / np.diff(self.s)[:, None]

    @cached_property
    def _breaks(self) -> list[float]:
        return self.s.tolist()

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """q(s) and dq/ds there."""
        # Python's bisect and clamps: numpy's scalar calls cost microseconds each, and this runs every tick.
        breaks = self._breaks
        k = min(max(bisect.bisect_right(breaks, s) - 1, 0), len(breaks) - 2)
        slope = self.slopes[k]
        return self.q[k] + (s - breaks[k]) * slope, slope

    def at_many(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`at` at each of `s`: (n, 7) positions and slopes, the same numbers."""
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        slope = self.slopes[k]
        return self.q[k] + (s - self.s[k])[:, None] * slope, slope


class JointTrajectory:
    """A timed motion of one arm's seven joints (chain order), starting and ending at rest.

    A ruckig profile either of the joints themselves or of a path parameter mapped onto the joints
    through `path`.
    """

    def __init__(self, profile: ruckig.Trajectory, path: JointPath | None = None) -> None:
        self._profile = profile
        self._path = path

    @property
    def duration(self) -> float:
        return float(self._profile.duration)

    def sample_many(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`sample` at each of `times`: (n, 7) positions and velocities, the same numbers."""
        duration = self._profile.duration
        states = [self._profile.at_time(min(max(float(t), 0.0), duration))[:2] for t in times]
        dofs = self._profile.degrees_of_freedom
        positions = np.array([p for p, _ in states]).reshape(len(states), dofs)
        velocities = np.array([v for _, v in states]).reshape(len(states), dofs)
        if self._path is None:
            return positions, velocities
        q, dq_ds = self._path.at_many(positions[:, 0])
        return q, dq_ds * velocities[:, :1]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities at time t from the start (held at the ends outside)."""
        position, velocity, _ = self._profile.at_time(min(max(float(t), 0.0), self._profile.duration))
        if self._path is None:
            return np.array(position), np.array(velocity)
        q, dq_ds = self._path.at(position[0])
        return q, dq_ds * velocity[0]


def plan_joint_move(q_start: np.ndarray, q_goal: np.ndarray, limits: JointLimits) -> JointTrajectory:
    """Point-to-point joint move (MoveJ): every joint starts and stops together, within its limits."""
    return JointTrajectory(_rest_to_rest_profile(np.asarray(q_start, float), np.asarray(q_goal, float),
                                                 limits.velocity, limits.acceleration, limits.jerk,
                                                 "joint move"))


class ArmIK:
    """mink IK for one arm at a time on a model with only the robot's degrees of freedom.

    Build it once on the cell with welded pieces (`compile_scene(free_pieces=False)`). Full qpos
    vectors of that model or of the cell with free pieces are accepted: the robot's joints come
    first in both.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.configuration = mink.Configuration(model)
        margin = 1.01 * LIMIT_MARGIN_RAD
        limited = model.jnt_limited.astype(bool)
        self._inner_low = np.where(limited, model.jnt_range[:, 0] + margin, -np.inf)[model.jnt_qposadr.argsort()]
        self._inner_high = np.where(limited, model.jnt_range[:, 1] - margin, np.inf)[model.jnt_qposadr.argsort()]
        arm_joints = [name for arm in ("right", "left") for name in arm_joint_names(arm)]
        # Solved poses by their inputs: the joints, or the MotionError of a pose IK does not reach
        # (the costly case: every iteration is spent).
        self._solved: dict[bytes, np.ndarray | MotionError] = {}
        # Built once per arm: a freezing task's construction is a tenth of a line's waypoint solve.
        self._freezing = {arm: freeze_all_but_arm(model, arm) for arm in ("right", "left")}
        self.limits = [
            mink.ConfigurationLimit(model, min_distance_from_limits=LIMIT_MARGIN_RAD),
            mink.VelocityLimit(model, {name: model.numeric(f"max_velocity/{name}").data[0] for name in arm_joints}),
        ]

    def _load(self, q_full: np.ndarray) -> None:
        # Joints at a limit (open fingers at 25 mm) would make ConfigurationLimit's margin infeasible
        # even for the frozen ones: the solve starts from them kept just inside their margins.
        q = np.clip(np.asarray(q_full, float)[:self.model.nq], self._inner_low, self._inner_high)
        self.configuration.update(q)

    def _arm_q(self, arm: str) -> np.ndarray:
        return self.configuration.q[arm_qpos_addresses(self.model, arm)].copy()

    def tcp_pose(self, q_full: np.ndarray, arm: str, site: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of the arm's TCP (or another tool site) at q_full."""
        self._load(q_full)
        pose = self.configuration.get_transform_frame_to_world(site or tcp_site(arm), "site")
        return pose.translation().copy(), pose.rotation().as_matrix()

    def _converge(self, arm: str, position: np.ndarray, rotation: np.ndarray, iterations: int,
                  posture: bool, site: str | None) -> tuple[float, float]:
        """Iterate from the loaded configuration (the posture held for the first half of a long
        solve); returns the final position and orientation errors."""
        return converge(self.configuration, tcp_frame_task(arm, position, rotation, site), self.limits,
                        [self._freezing[arm]], iterations, IK_POSITION_TOLERANCE_M,
                        IK_ORIENTATION_TOLERANCE_RAD, iterations // 2 if posture else 0)

    def solve_pose(self, q_seed_full: np.ndarray, arm: str, position: np.ndarray,
                   rotation: np.ndarray, site: str | None = None) -> np.ndarray:
        """The arm's seven joints that put its TCP (or `site`) at the pose, solved from q_seed_full."""
        key = b"".join([np.asarray(q_seed_full, float)[:self.model.nq].tobytes(), arm.encode(), (site or "").encode(),
                        np.asarray(position, float).tobytes(), np.asarray(rotation, float).tobytes()])
        solved = self._solved.get(key)
        if solved is None:
            try:
                solved = self._solve_pose(q_seed_full, arm, position, rotation, site)
            except MotionError as error:
                solved = error
            if len(self._solved) >= IK_CACHE_SIZE:
                self._solved.clear()
            self._solved[key] = solved
        if isinstance(solved, MotionError):
            raise MotionError(str(solved))
        return solved.copy()

    def _solve_pose(self, q_seed_full: np.ndarray, arm: str, position: np.ndarray, rotation: np.ndarray,
                    site: str | None) -> np.ndarray:
        self._load(q_seed_full)
        position_error, orientation_error = self._converge(arm, position, rotation, IK_POSE_ITERATIONS,
                                                           posture=True, site=site)
        if position_error > MAX_POSITION_ERROR_M or orientation_error > MAX_ORIENTATION_ERROR_RAD:
            raise MotionError(f"{arm} arm: no IK solution for the TCP at {np.round(position, 4).tolist()} "
                              f"(error {position_error * 1e3:.1f} mm, {np.degrees(orientation_error):.1f} deg)")
        return self._arm_q(arm)

    def solve_line(self, q_start_full: np.ndarray, arm: str, goal_position: np.ndarray,
                   goal_rotation: np.ndarray | None = None, step: float = LINE_STEP_M,
                   site: str | None = None) -> JointPath:
        """Joint positions at waypoints every ~`step` along the straight TCP segment to the goal.

        The orientation is kept, or slerped to goal_rotation. Each waypoint is seeded with the
        previous solution, so that the joints move continuously.
        """
        start_position, start_rotation = self.tcp_pose(q_start_full, arm, site)
        goal_position = np.asarray(goal_position, float)
        length = float(np.linalg.norm(goal_position - start_position))
        if length < MIN_LINE_LENGTH_M:
            raise MotionError(f"{arm} arm: a line of {length * 1e3:.2f} mm is too short to time by its length")
        start_so3 = mink.SO3.from_matrix(start_rotation)
        goal_so3 = start_so3 if goal_rotation is None else mink.SO3.from_matrix(goal_rotation)
        fractions = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / step))) + 1)
        waypoints = [self._arm_q(arm)]
        for index, fraction in enumerate(fractions[1:], start=1):
            position = start_position + fraction * (goal_position - start_position)
            rotation = start_so3.interpolate(goal_so3, fraction).as_matrix()
            position_error, orientation_error = self._converge(arm, position, rotation, IK_WAYPOINT_ITERATIONS,
                                                               posture=False, site=site)
            if position_error > MAX_POSITION_ERROR_M or orientation_error > MAX_ORIENTATION_ERROR_RAD:
                raise MotionError(
                    f"{arm} arm: line to {np.round(goal_position, 4).tolist()} fails at waypoint {index} of "
                    f"{len(fractions) - 1}, TCP at {np.round(position, 4).tolist()} "
                    f"(error {position_error * 1e3:.1f} mm, {np.degrees(orientation_error):.1f} deg)")
            waypoints.append(self._arm_q(arm))
        return JointPath(fractions * length, np.array(waypoints))


def _path_limits(path: JointPath, limits: JointLimits) -> tuple[float, float, float]:
    """Velocity, acceleration and jerk limits of the path parameter (the TCP's arc length).

    Along the path a joint moves at q' ṡ and accelerates at q'' ṡ² + q' s̈; the limits are the TCP's,
    lowered so that every joint stays within its own with the largest |q'| and |q''| of the path.
    Jerk keeps only its q' s⃛ term.
    """
    slopes = path.slopes
    first = np.abs(slopes).max(axis=0)
    segment_mid = (path.s[:-1] + path.s[1:]) / 2
    second = (np.abs(np.diff(slopes, axis=0) / np.diff(segment_mid)[:, None]).max(axis=0)
              if len(slopes) > 1 else np.zeros_like(first))
    tiny = 1e-12
    velocity = min(TCP_MAX_VELOCITY, float(np.min(limits.velocity / np.maximum(first, tiny))),
                   float(np.min(np.sqrt(CURVATURE_SHARE * limits.acceleration / np.maximum(second, tiny)))))
    acceleration = min(TCP_MAX_ACCELERATION,
                       float(np.min((limits.acceleration - second * velocity**2) / np.maximum(first, tiny))))
    jerk = min(TCP_MAX_JERK, float(np.min(limits.jerk / np.maximum(first, tiny))))
    return velocity, acceleration, jerk


def plan_tcp_line(ik: ArmIK, q_start_full: np.ndarray, arm: str, goal_position: np.ndarray,
                  goal_rotation: np.ndarray | None = None, step: float = LINE_STEP_M,
                  site: str | None = None, limits: JointLimits | None = None) -> JointTrajectory:
    """Straight line (MoveL) of the TCP (or `site`) from where it is at q_start_full to goal_position,
    within the model's joint limits (or `limits`, e.g. lowered accelerations)."""
    path = ik.solve_line(q_start_full, arm, goal_position, goal_rotation, step, site)
    limits = limits or arm_limits(ik.model, arm)
    scale = min(1.0, float(np.min(limits.acceleration / arm_limits(ik.model, arm).acceleration)))
    velocity, acceleration, jerk = _path_limits(path, limits)
    # The TCP's own limits are lowered as the joints' are (as RAPID's AccSet lowers both).
    acceleration, jerk = min(acceleration, TCP_MAX_ACCELERATION * scale), min(jerk, TCP_MAX_JERK * scale)
    profile = _rest_to_rest_profile(np.array([0.0]), np.array([path.s[-1]]), np.array([velocity]),
                                    np.array([acceleration]), np.array([jerk]), f"{arm} arm line")
    return JointTrajectory(profile, path)


def servo_lead(model: mujoco.MjModel, actuators: np.ndarray) -> np.ndarray:
    """kv/kp of position actuators: the lag a set point must lead by (velocity feed-forward).

    A MuJoCo position actuator: gainprm[0] = kp, biasprm[1] = -kp, biasprm[2] = -kv.
    """
    return -model.actuator_biasprm[actuators, 2] / model.actuator_gainprm[actuators, 0]


class TrajectoryTracker:
    """Drives an arm's seven position actuators along a trajectory; the caller steps the simulation.

    The position servo lags by kv/kp (force kp (u − q) − kv q̇), so the set point leads by that
    much: ctrl = q_ref + (kv/kp) q̇_ref (velocity feed-forward).
    """

    def __init__(self, model: mujoco.MjModel, arm: str, trajectory: JointTrajectory, start_time: float,
                 feed_forward: bool = True) -> None:
        self.actuators = arm_actuators(model, arm)
        self.lead = servo_lead(model, self.actuators) if feed_forward else np.zeros(len(self.actuators))
        self.trajectory = trajectory
        self.start_time = start_time

    def reference(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        return self.trajectory.sample(time - self.start_time)

    def finished(self, time: float) -> bool:
        return time - self.start_time >= self.trajectory.duration

    def apply(self, data: mujoco.MjData) -> None:
        """Write the set points for data.time."""
        q, qd = self.reference(data.time)
        data.ctrl[self.actuators] = q + self.lead * qd


def run_trajectory(model: mujoco.MjModel, data: mujoco.MjData, arm: str, trajectory: JointTrajectory,
                   settle_tolerance: float = SETTLE_TOLERANCE_M, settle_timeout: float = SETTLE_TIMEOUT_S) -> float:
    """Execute the trajectory from data.time until its end and the TCP has settled; returns the time taken."""
    start = data.time
    tracker = TrajectoryTracker(model, arm, trajectory, start)
    goal = mujoco.MjData(model)
    goal.qpos[:] = data.qpos
    goal.qpos[arm_qpos_addresses(model, arm)] = trajectory.sample(trajectory.duration)[0]
    mujoco.mj_kinematics(model, goal)
    site = tcp_site(arm)
    goal_tcp = goal.site(site).xpos.copy()
    while not tracker.finished(data.time):
        tracker.apply(data)
        mujoco.mj_step(model, data)
    deadline = data.time + settle_timeout
    while np.linalg.norm(data.site(site).xpos - goal_tcp) > settle_tolerance:
        if data.time >= deadline:
            raise MotionError(f"{arm} arm: TCP {np.linalg.norm(data.site(site).xpos - goal_tcp) * 1e3:.2f} mm "
                              f"from its goal {settle_timeout} s after the end of the trajectory")
        tracker.apply(data)
        mujoco.mj_step(model, data)
    return data.time - start
