"""Reachability of the cell: inverse kinematics (mink) for every grasp and press pose of a product.

Each target is solved for its arm from `home`, the other arm held at `home`; the result is then
checked on the simulated cell (the full scene with its free pieces): TCP position and orientation
error, the margin to the joint limits and every contact of the robot with anything but the element
it grasps or presses.
"""

from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np

from cell.layout import ARMS, Layout, Target, fixture_copy_name
from cell.scene import compile_scene

# Pass criteria of issue 4.
MAX_POSITION_ERROR_MM = 1.0
MAX_ORIENTATION_ERROR_DEG = 1.0
ARM_AXES = (1, 2, 7, 3, 4, 5, 6)  # chain order
SIDE = {"right": "r", "left": "l"}

# IK (`converge`, for these targets and cell.motion's ArmIK): per iteration mink integrates a QP
# velocity over IK_DT (a VelocityLimit, where given, bounds that step); the posture task's cost
# against the frame task's 1.
IK_DT = 0.05
POSTURE_COST = 1e-3
# A target's solve, from `home`: the posture keeps it near `home` (no arm flips) for the first half.
IK_ITERATIONS = 300
IK_POSITION_TOLERANCE_M = 5e-5
IK_ORIENTATION_TOLERANCE_RAD = np.radians(0.05)
# A solve whose step is below this (rad, all joints) stands still: measured on the shaker's
# calibration, the posture phase comes to rest within 15-70 of its 150 iterations and a stalled
# solve within 40, then steps by 1e-13 or less, so what follows leaves the result as it is.
STATIONARY_STEP_RAD = 1e-10
# Joints kept this far (rad) from their limits; a finger at home is 12.5 mm from either end.
LIMIT_MARGIN_RAD = 0.01
# Clearance kept between the moving arm and everything it must not touch.
COLLISION_CLEARANCE_M = 0.005
COLLISION_DETECTION_M = 0.03


@dataclass(frozen=True)
class ReachTarget:
    """One grasp or press pose of one arm.

    `touched_body` is what it grasps or presses (contact allowed). `near_body` is what that rests on,
    a warehouse plate that the fingertips come within millimetres of: exempt from the IK's clearance,
    still checked for contact.
    """

    arm: str
    name: str
    position: np.ndarray
    yaw_deg: float
    touched_body: str
    near_body: str | None = None
    tool: str = "tcp"

    @property
    def site(self) -> str:
        """The gripper site brought to the pose: the fingers' tip or the vacuum pad's face."""
        return f"{self.tool}_{SIDE[self.arm]}"

    @property
    def rotation(self) -> np.ndarray:
        """Tool pointing down (gripper z = -world z), fingers opening along `yaw` from world x."""
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


@dataclass
class ReachResult:
    arm: str
    target: str
    position: list[float]
    position_error_mm: float
    orientation_error_deg: float
    joint_margin_deg: float
    collisions: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return (self.position_error_mm <= MAX_POSITION_ERROR_MM
                and self.orientation_error_deg <= MAX_ORIENTATION_ERROR_DEG
                and self.joint_margin_deg > 0.0 and not self.collisions)

    def as_dict(self) -> dict[str, object]:
        return {"arm": self.arm, "target": self.target, "position": self.position,
                "position_error_mm": self.position_error_mm,
                "orientation_error_deg": self.orientation_error_deg,
                "joint_margin_deg": self.joint_margin_deg, "collisions": self.collisions,
                "passed": self.passed}


def reach_targets(layout: Layout, model: mujoco.MjModel, data: mujoco.MjData) -> list[ReachTarget]:
    """Every pose an arm must reach: each cell of its warehouses, each target of the fixtures and
    each slot of the box; the fixtures' and the box's sites where `data` (the cell at rest) has them."""
    targets = []

    def add(target: Target, name: str, reference: np.ndarray, touched: str, near: str | None = None) -> None:
        targets.append(ReachTarget(target.arm, name, reference + target.at, target.yaw_deg, touched, near,
                                   target.tool))

    placements = layout.piece_placements()
    for warehouse in layout.warehouses.values():
        for target in warehouse.targets:
            for placement in placements:
                if placement.warehouse == warehouse.name:
                    add(target, f"{warehouse.name}[{placement.cell}]", placement.grasp_point, placement.body,
                        f"warehouse_{warehouse.name}")
    for fixture in layout.fixtures.values():
        for copy in range(1, len(fixture.centers) + 1):
            name = fixture_copy_name(fixture.name, copy)
            for target in fixture.targets:
                site = model.site(f"{name}_{target.site}").id
                add(target, f"{fixture.name}.{target.site}" + (f" (copy {copy})" if copy > 1 else ""),
                    data.site_xpos[site].copy(), model.body(model.site_bodyid[site]).name)
    for target in layout.box.targets:
        for k in range(1, layout.box.slots + 1):
            add(target, f"box.slot[{k}]", data.site(f"box_slot_{k}").xpos.copy(), "box")
    return sorted(targets, key=lambda t: (ARMS.index(t.arm), t.name))


def arm_joint_names(arm: str) -> list[str]:
    """The arm's seven joints in chain order."""
    return [f"yumi_joint_{axis}_{SIDE[arm]}" for axis in ARM_AXES]


# The suction cup's stroke (assets/yumi/yumi.xml): extended for vacuum work, else retracted.
VACUUM_EXTENDED, VACUUM_RETRACTED = 0.0, -0.05


def vacuum_stroke_joint(arm: str) -> str:
    return f"gripper_{SIDE[arm]}_vacuum_stroke"


def tcp_site(arm: str) -> str:
    return f"tcp_{SIDE[arm]}"


def freeze_all_but_arm(model: mujoco.MjModel, arm: str) -> mink.DofFreezingTask:
    """An IK constraint that moves only the arm's joints: the other arm and the fingers stay put."""
    arm_dofs = {model.jnt_dofadr[model.joint(name).id] for name in arm_joint_names(arm)}
    return mink.DofFreezingTask(model, dof_indices=[d for d in range(model.nv) if d not in arm_dofs])


def tcp_frame_task(arm: str, position: np.ndarray, rotation: np.ndarray, site: str | None = None) -> mink.FrameTask:
    """An IK task that puts a tool site of the arm (its TCP by default) at `position` with `rotation`."""
    task = mink.FrameTask(site or tcp_site(arm), "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3)
    task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), position))
    return task


def converge(configuration: mink.Configuration, frame: mink.FrameTask, limits: list[mink.Limit],
             constraints: list[mink.Task], iterations: int, position_tolerance: float,
             orientation_tolerance: float, posture_iterations: int) -> tuple[float, float]:
    """Iterate mink IK from `configuration` (updated in place) towards the frame task, at most
    `iterations` times, until its error is within the tolerances (m, rad); returns the final position
    and orientation errors. A posture task holds the start for the first `posture_iterations` (a long
    solve stays near its seed: no arm flip), or until the solve stands still, and is then dropped so
    that it cannot bias the pose. A step without a feasible solution, or one that stands still short
    of the tolerances (a stalled solve: further iterations repeat it), ends the solve where it is."""
    holding = posture_iterations > 0
    if holding:
        posture = mink.PostureTask(configuration.model, cost=POSTURE_COST)
        posture.set_target_from_configuration(configuration)
    for iteration in range(iterations):
        error = frame.compute_error(configuration)
        if np.linalg.norm(error[:3]) < position_tolerance and np.linalg.norm(error[3:]) < orientation_tolerance:
            break
        holding = holding and iteration < posture_iterations
        try:
            velocity = mink.solve_ik(configuration, [frame, posture] if holding else [frame], IK_DT, "daqp",
                                     damping=1e-6, limits=limits, constraints=constraints)
        except mink.NoSolutionFound:
            break
        if np.linalg.norm(velocity) * IK_DT < STATIONARY_STEP_RAD:
            if not holding:
                break
            holding = False  # the posture has done its work: the rest polishes the pose alone
        configuration.integrate_inplace(velocity, IK_DT)
    error = frame.compute_error(configuration)
    return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))


def subtree_bodies(model: mujoco.MjModel, root: str) -> set[int]:
    """The body named `root` and every body below it."""
    root_id = model.body(root).id
    bodies = {root_id}
    for body in range(root_id + 1, model.nbody):
        if model.body_parentid[body] in bodies:
            bodies.add(body)
    return bodies


def _collision_geoms(model: mujoco.MjModel, bodies: set[int]) -> list[int]:
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and model.geom_contype[g]]


class ReachSolver:
    """IK on the cell with welded pieces (robot dofs only); checks on the cell with free pieces."""

    def __init__(self, layout: Layout) -> None:
        self.ik_model = compile_scene(layout, free_pieces=False)
        self.sim_model = compile_scene(layout, free_pieces=True)
        self.sim_data = mujoco.MjData(self.sim_model)
        self.home_key = self.sim_model.key("home").id
        self.robot_bodies = subtree_bodies(self.sim_model, "yumi_body")
        self.configuration = mink.Configuration(self.ik_model)
        self.configuration_limit = mink.ConfigurationLimit(self.ik_model, min_distance_from_limits=LIMIT_MARGIN_RAD)
        self.layout = layout

    def targets(self) -> list[ReachTarget]:
        """The layout's targets, the fixtures' and the box's where the cell at rest has them."""
        data = mujoco.MjData(self.sim_model)
        mujoco.mj_resetDataKeyframe(self.sim_model, data, self.home_key)
        mujoco.mj_forward(self.sim_model, data)
        return reach_targets(self.layout, self.sim_model, data)

    def _arm_joints(self, model: mujoco.MjModel, arm: str) -> list[int]:
        return [model.joint(name).id for name in arm_joint_names(arm)]

    def _arm_bodies(self, model: mujoco.MjModel, arm: str) -> set[int]:
        return subtree_bodies(model, f"yumi_link_1_{SIDE[arm]}")

    def _collision_limit(self, target: ReachTarget) -> mink.CollisionAvoidanceLimit:
        model = self.ik_model
        arm = _collision_geoms(model, self._arm_bodies(model, target.arm))
        exempt = self._arm_bodies(model, target.arm) | {
            model.body(name).id for name in (target.touched_body, target.near_body) if name}
        obstacles = [g for g in range(model.ngeom)
                     if model.geom_contype[g] and model.geom_bodyid[g] not in exempt
                     and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
        return mink.CollisionAvoidanceLimit(
            model, geom_pairs=[(arm, obstacles)], minimum_distance_from_collisions=COLLISION_CLEARANCE_M,
            collision_detection_distance=COLLISION_DETECTION_M)

    def solve(self, target: ReachTarget) -> ReachResult:
        model, configuration = self.ik_model, self.configuration
        configuration.update_from_keyframe("home")
        if target.tool == "vacuum":  # the suction cup extended, as it is for vacuum work
            q = configuration.q.copy()
            q[model.jnt_qposadr[model.joint(vacuum_stroke_joint(target.arm)).id]] = VACUUM_EXTENDED
            configuration.update(q)
        # The other arm and the fingers stay where home put them; a solve without a feasible step
        # reports the last configuration, which fails its checks.
        converge(configuration, tcp_frame_task(target.arm, target.position, target.rotation, target.site),
                 [self.configuration_limit, self._collision_limit(target)], [freeze_all_but_arm(model, target.arm)],
                 IK_ITERATIONS, IK_POSITION_TOLERANCE_M, IK_ORIENTATION_TOLERANCE_RAD, IK_ITERATIONS // 2)
        return self.check(target, configuration.q)

    def check(self, target: ReachTarget, robot_qpos: np.ndarray) -> ReachResult:
        """Errors, limit margin and contacts of the solved pose, on the simulated cell."""
        model, data = self.sim_model, self.sim_data
        mujoco.mj_resetDataKeyframe(model, data, self.home_key)
        data.qpos[:robot_qpos.size] = robot_qpos  # the robot's joints come first in both models
        mujoco.mj_forward(model, data)
        site = data.site(target.site)
        position_error = np.linalg.norm(site.xpos - target.position)
        relative = target.rotation.T @ site.xmat.reshape(3, 3)
        orientation_error = np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))
        margins = []
        for joint in self._arm_joints(model, target.arm):
            q = data.qpos[model.jnt_qposadr[joint]]
            low, high = model.jnt_range[joint]
            margins.append(min(q - low, high - q))
        touched = model.body(target.touched_body).id
        collisions = set()
        for contact in data.contact[:data.ncon]:
            bodies = (model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2])
            if not any(b in self.robot_bodies for b in bodies) or touched in bodies:
                continue
            names = [model.geom(g).name or model.body(b).name
                     for g, b in ((contact.geom1, bodies[0]), (contact.geom2, bodies[1]))]
            collisions.add(" - ".join(sorted(names)))
        return ReachResult(target.arm, target.name, [round(float(v), 4) for v in target.position],
                           round(float(position_error * 1e3), 4), round(float(np.degrees(orientation_error)), 4),
                           round(float(np.degrees(min(margins))), 2), sorted(collisions))


def check_reach(layout: Layout) -> list[ReachResult]:
    """Solve and check every target of a product's layout."""
    solver = ReachSolver(layout)
    return [solver.solve(target) for target in solver.targets()]
