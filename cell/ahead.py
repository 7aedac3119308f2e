"""Commands planned ahead: a skill's open-loop stretch (a timed trajectory, a hold, a finger stroke,
a human's carry, a wait for the other arm) given for every control tick of it at once.

A skill is a generator run once per control tick; where it knows what it will write in the ticks to
come, it yields an `Ahead` instead of None, and `Driven` writes its rows tick by tick without running
the skill again, until the rows end or the plan's `until()` holds (the condition the skill would
have tested at each tick). The executor steps ticks that every running skill planned without the
skills (cell/executor.py: `_run_planned`). The rows are the numbers the skill would have written
tick by tick: their times are the ones the physics reaches (`tick_times`).
"""

from collections.abc import Callable, Generator
from dataclasses import dataclass
from itertools import islice, takewhile

import mujoco
import numpy as np

from cell.arm import Arm
from cell.motion import tick_times

# The longest plan of a stretch whose end is a condition (a wait): a longer wait plans again.
WAIT_PLAN_TICKS = 250


@dataclass(frozen=True)
class Ahead:
    """The commands of the next `ticks` control ticks (row k at the k-th tick from now, k = 0 now):
    the arm's reference `q_ref[k]`, `ctrl[k]` on the actuators `actuators`, the mocap body's pose
    `mocap_pose[k]` (position, quaternion); each where given. With `until`, the plan ends at the
    first tick after the first where `until()` holds; `along()` is called at every tick once its row
    is written (a human's hand moving the loose pieces it carries along with what it holds)."""

    ticks: int
    arm: Arm | None = None
    q_ref: np.ndarray | None = None  # (ticks, 7)
    actuators: np.ndarray | None = None  # (m,) indices into data.ctrl
    ctrl: np.ndarray | None = None  # (ticks, m)
    mocap: int | None = None
    mocap_pose: np.ndarray | None = None  # (ticks, 7)
    until: Callable[[], bool] | None = None
    along: Callable[[], None] | None = None

    def write(self, data: mujoco.MjData, tick: int) -> None:
        if self.arm is not None:
            self.arm.q_ref = self.q_ref[tick].copy()
        if self.actuators is not None:
            data.ctrl[self.actuators] = self.ctrl[tick]
        if self.mocap is not None:
            data.mocap_pos[self.mocap] = self.mocap_pose[tick, :3]
            data.mocap_quat[self.mocap] = self.mocap_pose[tick, 3:]
        if self.along is not None:
            self.along()


Skill = Generator[Ahead | None, None, None]


def hold(arm: Arm, ticks: int, until: Callable[[], bool] | None = None, actuators: tuple[int, ...] = (),
         values: np.ndarray | None = None) -> Ahead:
    """The arm held at its reference for `ticks` ticks (and `values[k]`, (ticks, m), on the other
    `actuators`): what `Arm.hold` writes each tick."""
    held = np.broadcast_to(arm.q_ref.copy(), (ticks, len(arm.actuators)))
    if not actuators:
        return Ahead(ticks, arm, held, arm.actuators, held, until=until)
    return Ahead(ticks, arm, held, np.append(arm.actuators, actuators), np.column_stack([held, values]), until=until)


def ticks_while(model: mujoco.MjModel, data: mujoco.MjData, before: Callable[[float], bool],
                most: int | None = None) -> list[float]:
    """The times of the ticks from now on while `before(time)` holds (at most `most` of them)."""
    return list(islice(takewhile(before, tick_times(model, data)), most))


def rows_left(plan: Ahead | None, row: int) -> int:
    """Rows of `plan` from `row` on still to write: none once its `until()` holds (the skill runs on)."""
    if plan is None or row >= plan.ticks or (plan.until is not None and plan.until()):
        return 0
    return plan.ticks - row


class Driven:
    """A skill driven one control tick at a time: the next row of the commands it planned ahead,
    or else the skill run on to its next command. `tick` raises what the skill raises (its end,
    its failure)."""

    def __init__(self, skill: Skill) -> None:
        self.skill = skill
        self._plan: Ahead | None = None
        self._row = 0

    @property
    def planned(self) -> int:
        """Ticks from this one on whose commands are planned: the skill need not run in them."""
        return rows_left(self._plan, self._row)

    def tick(self, data: mujoco.MjData) -> None:
        if self.planned:
            self.advance(data)
            return
        self._plan = next(self.skill)
        if self._plan is not None:
            self._plan.write(data, 0)
            self._row = 1

    def advance(self, data: mujoco.MjData) -> None:
        """Write the next planned row (where `planned` says there is one)."""
        self._plan.write(data, self._row)
        self._row += 1

    def close(self) -> None:
        self.skill.close()
