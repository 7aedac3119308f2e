"""The robot's skills in the simulated cell: each primitive on its own, each robot sub-action of the
shaker in cell 1 and cell 6, and the failures a run reports with their cause (cell/skills.py,
cell/executor.py, cell/subactions.py)."""

import dataclasses
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cell.assembly import THREAD_HOME as ROBOT_THREAD_HOME
from cell.calibration import RunTask, human_setup, reference_means, run_task, setup_path
from cell.ahead import Driven
from cell.controllers import FINGER_OPEN, PRESS_HOLD, alongside, fingers_to
from cell.executor import Execution, execute_step
from cell.motion import control_period
from cell.product import Product, load_product
from cell.simulation import CellSim
from cell.skills import ACTIVITIES, ArmSkills, Skill
from cell.subactions import SkillBook, SkillsError, SubAction, load_skills
from conftest import THESIS_DURATIONS
from twin.mdp import AssemblyMDP

HUMAN = "Human"
HUMAN_SECONDS = 0.8  # the human's setup is not timed: fast
PRODUCT = 1
LIFTED_M = 0.1
# The human turns a thread to 99 % (kinematically); the robot's is home as the model defines it
# (cell/assembly.py: within a tenth of the travel, the rest the stiff seat of the piece's face).
HUMAN_THREAD_HOME = 0.98
# Simulated durations must stay within these factors of thesis table 5.1 (RobotStudio's): issue 8.
DURATION_FACTORS = (0.5, 2.0)
# An empty corner of the table, far out of the right arm's reach.
FAR_CORNER = np.array([0.80, -0.80])
TABLE_TOP_Z = 0.75  # assets/cell/cell.toml [table] top_height
ARMS = ("YuMiR", "YuMiL")
SHAKER = load_product()


@pytest.fixture(scope="module")
def shaker() -> Product:
    return SHAKER


@pytest.fixture(scope="module")
def cell(shaker: Product) -> CellSim:
    return CellSim(shaker.layout, shaker.agents)


@pytest.fixture(scope="module")
def book(shaker: Product) -> SkillBook:
    return shaker.skills


@pytest.fixture(scope="module")
def mdp(shaker: Product) -> AssemblyMDP:
    return shaker.mdp


@pytest.fixture(autouse=True)
def fresh_cell(cell: CellSim) -> CellSim:
    cell.reset()
    return cell


def drive(cell: CellSim, skill: Skill, max_seconds: float = 20.0,
          watch: Callable[[], None] | None = None) -> None:
    """Run one primitive to its end, one control tick at a time, at most `max_seconds` simulated."""
    driven = Driven(skill)
    for _ in range(int(max_seconds / cell.control_dt)):
        try:
            driven.tick(cell.data)
        except StopIteration:
            return
        cell.step()
        if watch is not None:
            watch()
    raise AssertionError(f"the primitive was still running after {max_seconds} s")


def settle(cell: CellSim, seconds: float = 0.3) -> None:
    for _ in range(int(seconds / cell.control_dt)):
        for arm in cell.arms.values():
            arm.hold(cell.data)
        cell.step()


def put_piece(cell: CellSim, body: int, position: np.ndarray, rotation: np.ndarray = np.eye(3)) -> None:
    """Set a free piece at a pose, at rest."""
    joint = cell.model.body_jntadr[body]
    address, dof = cell.model.jnt_qposadr[joint], cell.model.jnt_dofadr[joint]
    quaternion = np.zeros(4)
    mujoco.mju_mat2Quat(quaternion, rotation.flatten())
    cell.data.qpos[address:address + 7] = [*position, *quaternion]
    cell.data.qvel[dof:dof + 6] = 0.0
    mujoco.mj_forward(cell.model, cell.data)


def human_does(cell: CellSim, book: SkillBook, *names: str) -> None:
    for name in names:
        [execution] = execute_step(cell, book, {HUMAN: name}, PRODUCT, {HUMAN: HUMAN_SECONDS})
        assert execution.ok, f"setup {name}: {execution.cause}: {execution.detail}"


def skills_of(cell: CellSim, agent: str, *pieces: str) -> ArmSkills:
    side = {"YuMiR": "right", "YuMiL": "left"}[agent]
    handled = tuple(cell.piece_body(p, PRODUCT, agent) for p in pieces)
    return ArmSkills(cell, cell.arms[side], PRODUCT, agent, handled)


# ---- primitives ------------------------------------------------------------------------------


def test_vacuum_pick_lifts_the_vortex_with_the_pad(cell: CellSim) -> None:
    skills = skills_of(cell, "YuMiR", "vortex")
    vortex, pad = skills.piece("vortex"), skills.arm.vacuum_site
    start = cell.data.xpos[vortex].copy()
    drive(cell, skills.vacuum_pick("vortex"))
    assert cell.data.xpos[vortex, 2] - start[2] >= LIFTED_M
    # Held under the pad, centred on it.
    assert np.linalg.norm((cell.data.site_xpos[pad] - cell.data.xpos[vortex])[:2]) < 0.003
    assert cell.data.ctrl[skills.arm.vacuum_actuator] == 1.0


def test_place_sets_the_vortex_on_a_seat_and_lets_go(cell: CellSim) -> None:
    skills = skills_of(cell, "YuMiR", "vortex")
    vortex = skills.piece("vortex")
    drive(cell, skills.vacuum_pick("vortex"))
    drive(cell, skills.place("vortex", "caps_support.small_cap_seat"))
    settle(cell)
    seat, _ = cell.frame("caps_support.small_cap_seat", PRODUCT)
    assert np.linalg.norm(cell.data.xpos[vortex] - seat) * 1e3 < 3.0
    assert cell.data.ctrl[skills.arm.vacuum_actuator] == 0.0
    assert skills.held is None and cell.at_rest(vortex)


def test_finger_pick_lifts_the_small_cap_between_the_fingers(cell: CellSim) -> None:
    skills = skills_of(cell, "YuMiR", "small_cap")
    cap = skills.piece("small_cap")
    start_z = cell.data.xpos[cap, 2]
    drive(cell, skills.finger_pick("small_cap"))
    assert cell.data.xpos[cap, 2] - start_z >= LIFTED_M
    assert cell.touching(set(skills.arm.finger_geoms), cap)


def test_press_reaches_its_force_and_snaps_the_filter_into_the_large_cap(cell: CellSim, book: SkillBook) -> None:
    human_does(cell, book, "Place_C2")
    filter_, large_cap = (cell.piece_body(p, PRODUCT, "YuMiL") for p in ("filter", "large_cap"))
    cup, cup_rotation = cell.frame("large_cap.cup", PRODUCT)
    put_piece(cell, filter_, cup + cup_rotation[:, 2] * 0.002, cup_rotation)
    settle(cell)
    assert not cell.assembly.is_attached(filter_, large_cap)
    skills = skills_of(cell, "YuMiL", "filter")
    peak = [0.0]

    def watch() -> None:
        peak[0] = max(peak[0], cell.contact_force(skills.arm.bodies))

    drive(cell, skills.press("filter.top", 20.0, ["filter", "large_cap"], tool="vacuum"), watch=watch)
    assert peak[0] >= 0.9 * 20.0
    assert cell.assembly.is_attached(filter_, large_cap)


def test_a_vacuum_pull_that_loses_the_piece_seals_on_it_again_and_slides_it_the_whole_way(
        cell: CellSim, book: SkillBook) -> None:
    """Press_Glass's slide of the glass out from under the ram, the vacuum lost for 0.1 s half-way
    (the cup came off a rocking glass so in calibration): the slide is finished, not reported dropped."""
    human_does(cell, book, "Place_Glass")
    skills = skills_of(cell, "YuMiL", "glass", "foot")
    glass = skills.piece("glass")
    drive(cell, skills.press("hand_press.knob", 15.0, ["glass", "foot"], travel=0.04))
    start, pull = cell.data.xpos[glass].copy(), 0.086
    vacuum = skills.arm.vacuum_actuator
    lost = []

    def watch() -> None:
        moved = np.linalg.norm((cell.data.xpos[glass] - start)[:2])
        if moved > 0.04 and len(lost) < int(0.1 / cell.control_dt):
            cell.data.ctrl[vacuum] = 0.0
            lost.append(moved)
        elif lost:
            cell.data.ctrl[vacuum] = 1.0

    drive(cell, skills.vacuum_pick("glass", at="glass.side", pull=pull, lift=False), watch=watch)
    assert lost, "the vacuum was never switched off"
    assert np.linalg.norm((cell.data.xpos[glass] - start)[:2]) > pull - 0.003
    assert cell.touching({skills.arm.vacuum_pad_geom}, glass)


def _gap_to(cell: CellSim, geom: int, body: int) -> float:
    """The least distance (m, up to 5 cm) from a geom to the geoms of a body, where they are now."""
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(cell.model, cell.data, geom, other, 0.05, fromto)
               for other in np.flatnonzero(cell.model.geom_bodyid == body))


@pytest.mark.parametrize("pull", [0.095, 0.1])
def test_a_cup_released_after_a_long_pull_backs_off_only_as_far_as_it_stays_clear_of_the_neighbour(
        cell: CellSim, book: SkillBook, pull: float) -> None:
    """Press_Glass's slide ends with the cup beside the glass in warehouse cell 3; a slide that went
    long (9 mm with the cup's stretch in a learning run in the cell) and the release's 20 mm back-off
    took the cup's 1 mm contact margin onto that glass. The back-off stops short of it: at 95 mm the
    path check must see the glass's 17 geoms within 5 mm (MuJoCo's midphase prunes on the bodies'
    margins: the cup went to 2.9 mm when only the geoms' reached further), at 100 mm the whole
    back-off would take the cup to 0.9 mm."""
    human_does(cell, book, "Place_Glass")
    skills = skills_of(cell, "YuMiL", "glass", "foot")
    drive(cell, skills.press("hand_press.knob", 15.0, ["glass", "foot"], travel=0.04))
    drive(cell, skills.vacuum_pick("glass", at="glass.side", pull=pull, lift=False))
    neighbour, pad = cell.piece_body("glass", 3, "YuMiL"), skills.arm.vacuum_pad_geom
    gaps = []
    drive(cell, skills.release(), watch=lambda: gaps.append(_gap_to(cell, pad, neighbour)))
    assert min(gaps) > 0.004, f"the cup came {min(gaps) * 1e3:.1f} mm from the neighbouring glass"


def test_a_hand_runs_alongside_a_motion_step_by_step_until_both_end(cell: CellSim) -> None:
    steps: list[str] = []

    def controller(name: str, count: int) -> Skill:
        for _ in range(count):
            steps.append(name)
            yield

    # One yield per control tick for both: the hand's command first, then the motion's.
    arm = cell.arms["right"]
    assert sum(1 for _ in alongside(arm, cell.data, controller("motion", 3), controller("hand", 5))) == 5
    assert steps == ["hand", "motion"] * 3 + ["hand"] * 2


def test_fingers_stroking_on_after_a_motion_hold_the_arm_where_the_motion_left_it(cell: CellSim) -> None:
    arm = cell.arms["right"]
    start = arm.q_ref.copy()
    moved = start + np.radians(5.0)

    def motion() -> Skill:
        for _ in range(3):
            arm.command(cell.data, moved)
            yield

    # The fingers' stroke is planned ahead from the arm at `start`; it outlasts the motion.
    drive(cell, alongside(arm, cell.data, motion(), fingers_to(arm, cell.data, FINGER_OPEN)))
    np.testing.assert_allclose(arm.q_ref, moved)
    np.testing.assert_allclose(cell.data.ctrl[arm.actuators], moved)
    assert cell.data.ctrl[arm.finger_actuator] == pytest.approx(FINGER_OPEN)


def _wip_before_screw_c1(cell: CellSim, book: SkillBook, mdp: AssemblyMDP) -> None:
    for step in setup_path(mdp, "Screw_C1", ("YuMiR", "YuMiL")):
        human_does(cell, book, *step)


def test_the_human_screws_the_small_cap_to_the_thread_end(cell: CellSim, book: SkillBook, mdp: AssemblyMDP) -> None:
    _wip_before_screw_c1(cell, book, mdp)
    carrier = cell.thread_name("large_cap.spout", PRODUCT)
    assert cell.assembly.thread_progress(carrier, cell.data) < 0.5
    human_does(cell, book, "Screw_C1")
    assert cell.assembly.thread_progress(carrier, cell.data) >= HUMAN_THREAD_HOME
    assert cell.assembly.is_attached(cell.piece_body("small_cap", PRODUCT), cell.piece_body("large_cap", PRODUCT))


def test_the_robot_screws_the_small_cap_to_the_thread_end(cell: CellSim, book: SkillBook, mdp: AssemblyMDP) -> None:
    _wip_before_screw_c1(cell, book, mdp)
    # Only the first half of Screw_C1 by the human: the large cap turned over on its seat, spout up.
    turned_over = SubAction("Turn_C2", book.sub_action("Screw_C1").results[:1])
    human_does(cell, dataclasses.replace(book, sub_actions={**book.sub_actions, "Turn_C2": turned_over}), "Turn_C2")
    settle(cell)
    skills = skills_of(cell, "YuMiR", "small_cap", "large_cap")
    drive(cell, skills.finger_pick("small_cap"))
    drive(cell, skills.screw("small_cap", "large_cap.spout"), max_seconds=30.0)
    # Home as the model defines it: the last tenth of the travel is the stiff seat of the cap's face,
    # which the robot's turning stalls on (the kinematic human drives through it to 99 %).
    carrier = cell.thread_name("large_cap.spout", PRODUCT)
    assert cell.assembly.is_home(carrier, cell.data)
    assert cell.assembly.is_attached(cell.piece_body("small_cap", PRODUCT), cell.piece_body("large_cap", PRODUCT))


# ---- every robot sub-action in cell 1 and cell 6 -----------------------------------------------

# Outside the 0.5-2x of table 5.1, each explained in docs/calibration.md, by sub-action (or
# sub-action-cellN where only that cell is); strict: one that comes within it turns its test red
# until unmarked.
TOO_FAST = {
    "Place_C2": "3.7 s (cell 1) and 3.9 s (cell 6) against thesis 9.81 s: 0.38-0.40 of it",
    "Place_Manual-cell6": "3.9 s against thesis 8.785 s (0.45): the manuals' cell 6 is the nearest to its glass, "
                          "the fingers open on the way and the manual is let go 7 cm over the glass's floor",
}
TOO_SLOW: dict[str, str] = {}
CELLS = (1, 6)
ROBOT_RUNS = SHAKER.skills.robot_runs()


def _params(known: dict[str, str]) -> list:
    def marks(name: str, product: int) -> list:
        reason = known.get(f"{name}-cell{product}", known.get(name))
        return [pytest.mark.xfail(strict=True, reason=reason)] if reason else []

    return [pytest.param(name, agents, product, id=f"{name}-cell{product}", marks=marks(name, product))
            for name, agents in ROBOT_RUNS for product in CELLS]


@dataclasses.dataclass
class Outcome:
    executions: list[Execution]
    problems: list[str]  # result checks that do not hold, checked here from the simulated state
    splits: dict[str, dict[str, float]]  # each arm's time split (cell.skills.time_split)


@dataclasses.dataclass
class Outcomes:
    """The runs of the module, by (sub-action, agents, product), and the setup states they share."""

    runs: dict[tuple, Outcome] = dataclasses.field(default_factory=dict)
    setups: dict = dataclasses.field(default_factory=dict)


@pytest.fixture(scope="module")
def outcomes() -> Outcomes:
    return Outcomes()


def _result_problems(cell: CellSim, book: SkillBook, sub_action: SubAction, product: int, agent: str) -> list[str]:
    """The sub-action's results, checked from the simulated state independently of the executor."""
    problems = []
    for result in sub_action.results:
        body = cell.piece_body(result.piece, product, agent)
        if result.at is not None:
            position, rotation = cell.frame(result.at, product, agent)
            error_mm = np.linalg.norm(cell.data.xpos[body] - position - result.height * rotation[:, 2]) * 1e3
            if error_mm > (book.position_tolerance_mm if result.position_mm is None else result.position_mm):
                problems.append(f"{result.piece} {error_mm:.1f} mm from {result.at}")
        if result.attached_to is not None and not cell.assembly.is_attached(
                body, cell.piece_body(result.attached_to, product, agent)):
            problems.append(f"{result.piece} not attached to {result.attached_to}")
        if result.screwed_on is not None:
            progress = cell.assembly.thread_progress(cell.thread_name(result.screwed_on, product), cell.data)
            if progress < ROBOT_THREAD_HOME:
                problems.append(f"{result.piece} screwed {progress:.0%}")
    return problems


def _outcome(outcomes: Outcomes, cell: CellSim, book: SkillBook, mdp: AssemblyMDP, name: str,
             agents: tuple[str, ...], product: int) -> Outcome:
    """One run per sub-action and cell, shared by the tests that look at it."""
    key = (name, agents, product)
    if key not in outcomes.runs:
        task = RunTask(name, agents, product, 0, human_setup(mdp, name, agents, HUMAN), 0.0, 0.0, 0)
        result = run_task(cell, book, task, outcomes.setups)
        outcomes.runs[key] = Outcome(result.executions,
                                     _result_problems(cell, book, book.sub_action(name), product, agents[0]),
                                     result.splits)
    return outcomes.runs[key]


@pytest.mark.parametrize(("name", "agents", "product"), _params({}))
def test_each_robot_sub_action_succeeds_in_cells_1_and_6(outcomes: Outcomes, cell: CellSim, book: SkillBook,
                                                          mdp: AssemblyMDP, name: str, agents: tuple[str, ...],
                                                          product: int) -> None:
    outcome = _outcome(outcomes, cell, book, mdp, name, agents, product)
    assert [(e.agent, e.ok, e.cause, e.detail) for e in outcome.executions] == \
        [(agent, True, None, None) for agent in agents]
    assert outcome.problems == []


@pytest.mark.parametrize(("name", "agents", "product"), _params({**TOO_FAST, **TOO_SLOW}))
def test_each_robot_sub_action_takes_about_the_thesis_time(outcomes: Outcomes, cell: CellSim, book: SkillBook,
                                                            mdp: AssemblyMDP, name: str, agents: tuple[str, ...],
                                                            product: int) -> None:
    outcome = _outcome(outcomes, cell, book, mdp, name, agents, product)
    thesis = reference_means(THESIS_DURATIONS)
    low, high = DURATION_FACTORS
    for execution in outcome.executions:
        assert execution.ok, f"{execution.cause}: {execution.detail}"
        reference = thesis[(name, execution.agent)]
        assert low * reference <= execution.duration <= high * reference, \
            f"{execution.agent}: {execution.duration:.2f} s against the thesis' {reference} s"


def test_each_arms_time_is_split_tick_by_tick_by_what_it_did(outcomes: Outcomes, cell: CellSim, book: SkillBook,
                                                              mdp: AssemblyMDP) -> None:
    def split(name: str, agents: tuple[str, ...], agent: str) -> dict[str, float]:
        outcome = _outcome(outcomes, cell, book, mdp, name, agents, PRODUCT)
        [execution] = [e for e in outcome.executions if e.agent == agent]
        assert execution.ok, f"{execution.cause}: {execution.detail}"
        parts = outcome.splits[agent]
        # Every control tick of the execution in one activity: the parts add up to its duration.
        assert set(parts) == set(ACTIVITIES)
        assert abs(sum(parts.values()) - execution.duration) < 1.5 * control_period(cell.model)
        return parts

    place = split("Place_C1", ("YuMiR",), "YuMiR")
    # No AccSet, no press, no other arm: moving at the limits and the fingers' dwelling only.
    assert place["slowed"] == place["waiting"] == place["regrasp"] == 0.0
    assert place["moving"] > place["dwelling"] > 0.0
    right = split("Screw_C1", ("YuMiR", "YuMiL"), "YuMiR")
    # The right arm waits for the left's hand-off and turns the wrist at its screwing speed.
    assert right["waiting"] > 0.5 and right["slowed"] > 1.0
    glass = split("Press_Glass", ("YuMiL",), "YuMiL")
    # Guarded near the glass, the force held, and the carry at AccSet 50 %.
    assert glass["slowed"] > 1.0 and glass["dwelling"] > PRESS_HOLD and glass["waiting"] == 0.0


# ---- failures and their causes -------------------------------------------------------------------


@pytest.fixture(scope="module")
def missing_small_cap(cell: CellSim, book: SkillBook) -> tuple[Execution, str]:
    """Place_C1 with product 1's small cap taken out of its pocket to a far corner of the table."""
    cell.reset()
    cap = cell.piece_body("small_cap", PRODUCT, "YuMiR")
    put_piece(cell, cap, np.array([*FAR_CORNER, 0.751]))
    settle(cell)
    # The precondition: it lies at rest on the table top, touching nothing else.
    table = cell.model.geom("table_top").bodyid[0]
    assert abs(cell.data.xpos[cap, 2] - TABLE_TOP_Z) < 0.002 and cell.at_rest(cap)
    assert {other for _, other in cell.contacts_with(frozenset({cap}))} <= {table}
    [execution] = execute_step(cell, book, {"YuMiR": "Place_C1"}, PRODUCT)
    return execution, cell.model.body(cap).name


def test_a_missing_piece_fails_the_sub_action_with_its_cause(missing_small_cap: tuple[Execution, str]) -> None:
    execution, _ = missing_small_cap
    assert not execution.ok and (execution.sub_action, execution.product) == ("Place_C1", PRODUCT)
    # Place_C1 picks the small cap `from` its warehouse cell: it is not there.
    assert execution.cause == "missing piece"


def test_a_missing_piece_failure_names_the_piece(missing_small_cap: tuple[Execution, str]) -> None:
    execution, piece = missing_small_cap
    assert piece in execution.detail


UNREACHABLE_PLACE = """
[Place_C1]
result = [{ piece = "small_cap", at = "box.slot" }]

[Place_C1.YuMiR]
steps = [
  { do = "finger_pick", piece = "small_cap" },
  # The box is on the left arm's side of the cell.
  { do = "place", piece = "small_cap", at = "box.slot" },
]
"""


def test_an_unreachable_target_fails_with_cause_ik(cell: CellSim, tmp_path: Path) -> None:
    path = tmp_path / "unreachable.toml"
    path.write_text(UNREACHABLE_PLACE, encoding="utf-8")
    cap = cell.piece_body("small_cap", PRODUCT, "YuMiR")
    start_z = cell.data.xpos[cap, 2]
    [execution] = execute_step(cell, load_skills(path, ARMS), {"YuMiR": "Place_C1"}, PRODUCT)
    assert (execution.ok, execution.cause) == (False, "ik")
    assert "right arm" in execution.detail and "no IK solution" in execution.detail
    # It failed at the place, with the cap picked up, not at the pick.
    assert cell.data.xpos[cap, 2] - start_z >= LIFTED_M


def test_an_obstacle_on_the_seat_fails_with_cause_collision(cell: CellSim, book: SkillBook) -> None:
    obstacle = cell.piece_body("vortex", 2)
    seat, _ = cell.frame("caps_support.small_cap_seat", PRODUCT)
    put_piece(cell, obstacle, seat + [0.0, 0.0, 0.002])
    settle(cell)
    [execution] = execute_step(cell, book, {"YuMiR": "Place_C1"}, PRODUCT)
    assert (execution.ok, execution.cause) == (False, "collision")
    assert cell.model.body(obstacle).name in execution.detail


def test_a_piece_of_another_product_knocked_during_a_sub_action_fails_it(cell: CellSim, book: SkillBook,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """A shaker boxed before or a piece waiting in another cell must stay where it is: here the
    other product's vortex is knocked 20 mm aside while the human places product 1's glass."""
    knocked = cell.piece_body("vortex", 2)
    step, steps = cell.step_physics, []

    def step_and_knock() -> None:  # every tick's physics, a tick planned ahead's too
        step()
        steps.append(None)
        if len(steps) == 100:
            position = cell.data.xpos[knocked].copy()
            put_piece(cell, knocked, position + [0.02, 0.0, 0.0])

    monkeypatch.setattr(cell, "step_physics", step_and_knock)
    [execution] = execute_step(cell, book, {HUMAN: "Place_Glass"}, PRODUCT, {HUMAN: HUMAN_SECONDS})
    assert (execution.ok, execution.cause) == (False, "collision")
    assert execution.detail.startswith(f"{cell.model.body(knocked).name}, of another product, moved 2")


# ---- the skills file's user errors ---------------------------------------------------------------

PLACE_C1_RESULT = '[Place_C1]\nresult = [{ piece = "small_cap", at = "caps_support.small_cap_seat" }]\n'


@pytest.mark.parametrize(("steps_table", "message", "element"), [
    ('[Place_C1.YuMiR]\nsteps = [{ do = "teleport", piece = "small_cap" }]\n',
     "unknown primitive 'teleport'", "[Place_C1.YuMiR] step 1"),
    ('[Place_C1.YuMiR]\nsteps = [{ do = "finger_pick" }]\n',
     "missing key 'piece'", "[Place_C1.YuMiR] step 1 finger_pick"),
    ('[Place_C1.YuMiX]\nsteps = [{ do = "finger_pick", piece = "small_cap" }]\n',
     "unknown key 'YuMiX'", "[Place_C1]"),
    ('[Place_C1.YuMiR]\nsteps = [{ do = "finger_pick", piece = "small_cap", grasp_height = "low" }]\n',
     "'grasp_height' must be a finite number", "[Place_C1.YuMiR] step 1 finger_pick"),
], ids=["unknown-primitive", "missing-key", "unknown-arm", "not-a-number"])
def test_a_malformed_skills_file_names_the_file_and_the_sub_action(tmp_path: Path, steps_table: str, message: str,
                                                                   element: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(PLACE_C1_RESULT + "\n" + steps_table, encoding="utf-8")
    with pytest.raises(SkillsError) as error:
        load_skills(path, ARMS)
    assert str(error.value).startswith(f"{path}: {element}: ")
    assert message in str(error.value)


def test_a_human_job_dropped_mid_carry_leaves_the_pieces_colliding_and_a_restore_puts_back_the_model(
        cell: CellSim, book: SkillBook) -> None:
    """The human's hand switches a carried piece's collisions off while it carries it: a job dropped
    on the way (here at its timeout) switches them on again, and a saved state restores them too."""
    cap = cell.piece_body("small_cap", PRODUCT, HUMAN)
    geoms = [g for g in range(cell.model.ngeom) if cell.model.geom_bodyid[g] == cap]
    built = cell.model.geom_contype[geoms].copy()
    assert built.all()
    saved = cell.save()
    [execution] = execute_step(cell, book, {HUMAN: "Place_C1"}, PRODUCT, {HUMAN: 5.0}, timeout=0.5)
    assert (execution.ok, execution.cause) == (False, "timeout")
    np.testing.assert_array_equal(cell.model.geom_contype[geoms], built)
    # Switched off by hand (as a carry in progress has them) and then restored from the saved state.
    cell.model.geom_contype[geoms] = 0
    cell.restore(saved)
    np.testing.assert_array_equal(cell.model.geom_contype[geoms], built)


@pytest.mark.parametrize("result", [
    '{ piece = "small_cap", attached_to = "large_cap", facing = "large_cap" }',
    '{ piece = "small_cap", at = "caps_support.small_cap_seat", yaw = 10, facing = "large_cap" }',
], ids=["without-at", "with-yaw"])
def test_a_facing_result_needs_a_frame_and_no_yaw(tmp_path: Path, result: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(f"[Place_C1]\nresult = [{result}]\n", encoding="utf-8")
    with pytest.raises(SkillsError) as error:
        load_skills(path, ARMS)
    assert str(error.value).startswith(f"{path}: [Place_C1]")
    assert "'facing' turns a piece set `at` a frame: give it with `at`, and not with `yaw`" in str(error.value)


def test_the_human_boxes_a_shaker_beside_three_boxed_ones_its_leash_along_the_slots_facing(
        cell: CellSim, book: SkillBook) -> None:
    """Place_inBox's result turns the shaker by its large cap (`facing`), as the left arm holds it:
    the human set the fourth down at the heading it had, against a neighbour, 12 mm off and 9° tilted."""
    order = ["Place_C1", "Place_Glass", "Place_C2", "Press_Glass", "Press_Leash", "Manual_ready",
             "Press_VortexFilter", "Place_Manual", "Screw_C1", "Screw_C2", "Place_inBox"]
    for product in range(1, 5):
        for name in order:
            [execution] = execute_step(cell, book, {HUMAN: name}, product, {HUMAN: 2.0})
            assert execution.ok, f"product {product} {name}: {execution.cause}: {execution.detail}"
    slot = cell.frame("box.slot", 4, HUMAN)[1]
    leash = cell.data.xmat[cell.piece_body("large_cap", 4, HUMAN)].reshape(3, 3)[:, 0]
    assert float(leash[:2] @ slot[:2, 0]) / np.linalg.norm(leash[:2]) > np.cos(np.radians(5.0))
