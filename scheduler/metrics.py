"""Metrics of thesis §5.2: total reward and its moving average, episodes to the optimal policy,
regret (eq. 5.9), human and robot wait times (§5.2.3), throughput (eq. 5.12) and OEE (eq. 5.14–5.19).
"""

import math
from dataclasses import dataclass

import numpy as np

from twin.mdp import AssemblyMDP, robot_arms

MOVING_AVERAGE_EPISODES = 10  # the thesis' "10-episodes averaged total reward" (figures 5.2–5.3)
UTILISATION = 0.95  # thesis §5.2.3, assumed
QUALITY = 0.98  # thesis §5.2.3, assumed
WORK_IN_PROGRESS = 1.0  # products in process (Little's formula, eq. 5.12)
OPTIMAL_TOLERANCE_S = 1e-9  # a greedy path is optimal when its expected cycle time is this close


def moving_average(values: np.ndarray, window: int = MOVING_AVERAGE_EPISODES) -> np.ndarray:
    """Trailing mean over the last `window` episodes (fewer at the start)."""
    cumulative = np.cumsum(np.asarray(values, dtype=float))
    window_sums = cumulative.copy()
    window_sums[window:] -= cumulative[:-window]
    counts = np.minimum(np.arange(1, cumulative.size + 1), window)
    return window_sums / counts


def is_optimal(cycle_time: float | np.ndarray, optimal_cycle_time: float) -> np.ndarray | bool:
    """Optimal = expected cycle time equal to the policy-iteration optimum; so schedules that tie
    with the optimum in expected time count as optimal too."""
    return np.abs(np.asarray(cycle_time) - optimal_cycle_time) <= OPTIMAL_TOLERANCE_S


def episodes_to_optimal(greedy_cycle_times: np.ndarray, optimal_cycle_time: float) -> int | None:
    """Thesis §5.2: the episode from which the greedy path is optimal in every later episode.

    `greedy_cycle_times[k]` is the expected cycle time of the greedy path after episode k + 1.
    Returns the 1-based episode, or None when the greedy path after the last episode is not optimal.
    """
    optimal = is_optimal(greedy_cycle_times, optimal_cycle_time)
    if optimal.size == 0 or not optimal[-1]:
        return None
    not_optimal = np.flatnonzero(~optimal)
    return int(not_optimal[-1]) + 2 if not_optimal.size else 1


def regret(policy_cycle_times: np.ndarray, optimal_cycle_time: float) -> np.ndarray:
    """Eq. 5.9, L_K = K·V* − Σ_k E[V^π_k] for K = 1.. with V the (undiscounted) total reward, i.e.
    minus the expected cycle time; `policy_cycle_times[k - 1]` belongs to π_k, the policy returned
    at the end of episode k − 1 (π_1 is the greedy policy before learning)."""
    return np.cumsum(np.asarray(policy_cycle_times) - optimal_cycle_time)


def learning_phase_time(cycle_times: np.ndarray, converged_at: int | None) -> float | None:
    """§5.2.2.3: working time of the learning phase, the sum of the cycle times of its episodes."""
    return None if converged_at is None else float(np.sum(cycle_times[:converged_at]))


@dataclass(frozen=True)
class WaitSplit:
    """Which sub-agents count as robot and which as human for wait times (§5.2.3).

    The thesis compares the human with the longer of YuMiR and YuMiL. Generalised: the robot side is
    every arm sub-agent of `robot_arms` (its duration is the longest of them), the human side is
    every other sub-agent (the longest of them); an idle sub-agent lasts 0 s.
    """

    robot: np.ndarray  # indices of the arm sub-agents
    human: np.ndarray  # indices of the other sub-agents

    @classmethod
    def of(cls, mdp: AssemblyMDP) -> "WaitSplit":
        arms = robot_arms(mdp.sub_agents)
        robot = [k for k, agent in enumerate(mdp.sub_agents) if agent in arms]
        human = [k for k, agent in enumerate(mdp.sub_agents) if agent not in arms]
        return cls(robot=np.array(robot, dtype=int), human=np.array(human, dtype=int))

    def wait_times(self, durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Human and robot wait of each step from its per-sub-agent durations [steps, K]: the side
        that finishes first waits for the other, the other waits 0."""
        durations = np.atleast_2d(durations)
        robot = durations[:, self.robot].max(axis=1) if self.robot.size else np.zeros(len(durations))
        human = durations[:, self.human].max(axis=1) if self.human.size else np.zeros(len(durations))
        return np.maximum(robot - human, 0.0), np.maximum(human - robot, 0.0)


@dataclass(frozen=True)
class ScheduleIndexes:
    """The industrial indexes of one schedule at given durations (thesis §5.2.3); the rates are None
    where they are undefined: a cycle time of 0 s (or one so small that they overflow)."""

    cycle_time: float
    human_wait: float
    robot_wait: float
    throughput_per_hour: float | None
    human_efficiency: float | None
    robot_efficiency: float | None
    human_oee: float | None
    robot_oee: float | None


def _per_cycle(value: float, cycle_time: float) -> float | None:
    """`value / cycle_time`, None when the cycle time is 0 or the quotient overflows."""
    if cycle_time == 0:
        return None
    quotient = value / cycle_time
    return quotient if math.isfinite(quotient) else None


def _oee(efficiency: float | None) -> float | None:
    return None if efficiency is None else UTILISATION * efficiency * QUALITY  # eq. 5.14–5.19


def schedule_indexes(split: WaitSplit, step_durations: np.ndarray) -> ScheduleIndexes:
    """Cycle time, wait times, throughput (eq. 5.12–5.13) and OEE with each side's wait time
    (eq. 5.14–5.19; the thesis' "both options"). The utilised time of one product is its cycle time."""
    cycle_time = float(step_durations.max(axis=1).sum())
    human_wait, robot_wait = (float(w.sum()) for w in split.wait_times(step_durations))
    human_share, robot_share = (_per_cycle(wait, cycle_time) for wait in (human_wait, robot_wait))
    human_efficiency = None if human_share is None else 1.0 - human_share  # eq. 5.16
    robot_efficiency = None if robot_share is None else 1.0 - robot_share
    return ScheduleIndexes(
        cycle_time=cycle_time, human_wait=human_wait, robot_wait=robot_wait,
        throughput_per_hour=_per_cycle(WORK_IN_PROGRESS * 3600.0, cycle_time),
        human_efficiency=human_efficiency, robot_efficiency=robot_efficiency,
        human_oee=_oee(human_efficiency), robot_oee=_oee(robot_efficiency),
    )
