"""Reachability: every element an arm uses (thesis table 4.2) is reached within 1 mm and 1 degree."""

import numpy as np
import pytest

from cell.layout import default_layout
from cell.reach import ReachSolver, ReachTarget, check_reach

# Elements each arm must reach (thesis table 4.2 and §4.3, manual warehouse shared: the shaker's product.toml).
ARM_ELEMENTS = {
    "right": {"small_caps", "large_caps", "vortexes", "labels", "manuals", "caps_support.large_cap_seat"},
    "left": {"glasses", "filters", "manuals", "hand_press.knob", "box.slot", "caps_support.large_cap_seat"},
}


@pytest.fixture(scope="module")
def layout():
    return default_layout()


@pytest.fixture(scope="module")
def results(layout):
    return check_reach(layout)


@pytest.fixture(scope="module")
def solver(layout) -> ReachSolver:
    return ReachSolver(layout)


def test_targets_cover_every_cell_of_every_element_an_arm_uses(layout, solver: ReachSolver) -> None:
    targets = solver.targets()
    for arm, elements in ARM_ELEMENTS.items():
        names = [t.name for t in targets if t.arm == arm]
        assert {name.split("[")[0] for name in names} == elements
        for element in elements & set(layout.warehouses):
            assert sum(name.startswith(f"{element}[") for name in names) == 6


def test_every_target_passes(results) -> None:
    failed = [(r.arm, r.target, r.position_error_mm, r.orientation_error_deg, r.collisions)
              for r in results if not r.passed]
    assert not failed
    for result in results:
        assert result.position_error_mm <= 1.0 and result.orientation_error_deg <= 1.0
        assert result.joint_margin_deg > 0


def test_a_target_out_of_reach_fails(solver: ReachSolver) -> None:
    far = ReachTarget("right", "far", np.array([0.9, -0.6, 0.85]), 0.0, "table")
    result = solver.solve(far)
    assert not result.passed
    assert result.position_error_mm > 100


def _home_with(solver: ReachSolver, joint: str, delta: float) -> np.ndarray:
    model = solver.ik_model
    qpos = model.key("home").qpos.copy()
    qpos[model.jnt_qposadr[model.joint(joint).id]] += delta
    return qpos


def test_the_check_finds_a_collision_with_the_robot_body(solver: ReachSolver) -> None:
    target = ReachTarget("right", "probe", np.zeros(3), 0.0, "table")
    assert not solver.check(target, _home_with(solver, "yumi_joint_7_r", 0.0)).collisions
    # Axis 7 turned to -2.05 rad (inside its limits) swings the right gripper into the torso.
    result = solver.check(target, _home_with(solver, "yumi_joint_7_r", -1.25))
    assert result.joint_margin_deg > 0
    assert any("torso_collision" in c for c in result.collisions)
    assert not result.passed


def test_the_check_finds_a_joint_beyond_its_limit(solver: ReachSolver) -> None:
    target = ReachTarget("right", "probe", np.zeros(3), 0.0, "table")
    result = solver.check(target, _home_with(solver, "yumi_joint_3_r", 0.5))  # 1.5 rad > 1.396
    assert result.joint_margin_deg < 0
    assert not result.passed
