"""Seeded learning runs on the twin's environment, in parallel local processes (thesis §5.2).

Seed k gives two independent streams from numpy's SeedSequence(k): the environment's durations and
the learner's exploration; the same seed always gives the same numbers.
"""

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scheduler.delayed_q import DelayedQLearner
from scheduler.episodes import Learner, LearningTrace, run_episodes
from scheduler.model_based import DurationEstimates, ModelBasedLearner
from scheduler.metrics import episodes_to_optimal, is_optimal, learning_phase_time
from scheduler.q_learning import QLearner
from twin.durations import MAX_MEAN_S, RewardModel
from twin.env import AssemblyEnv
from twin.event_env import EventEnvironment, EventTwinEnv
from twin.errors import YumiCellError
from twin.inputs import size_text
from twin.mdp import AssemblyMDP
from twin.parallel import MAX_JOBS, parallel_map

if TYPE_CHECKING:  # the physics cell is imported only where a run learns in it
    from collections.abc import Callable

    from twin.rrd import RecordingParts
    from cell.agents import CellAgents
    from cell.env import CellEnv
    from cell.layout import Layout
    from cell.subactions import SkillBook

ALGORITHMS = ("q-learning", "delayed-q", "model-based")
# Where a learner learns: the twin (durations drawn from the table) or the physics cell (cell/env.py).
ENVIRONMENTS = ("twin", "cell")
MAX_PRIOR_WEIGHT = 1e6
# Long enough for the thesis' settings to converge in every seed on the full shaker MDP: Q-learning
# B-C with averaged reward at high variance (the learning phase sets how fast ε decays), Delayed
# Q-learning with m = 5 at high variance (~1500 episodes, table 5.5).
DEFAULT_EPISODES = {"q-learning": 1000, "delayed-q": 2000, "model-based": 200}
MAX_EPISODES = 1_000_000
MAX_SEEDS = 1_000
# What a run keeps per episode and seed: the four float64 series of its LearningTrace, and
# Q-learning's α and ε schedules; every seed's trace stays in memory until the run ends.
BYTES_PER_EPISODE = 6 * 8
MAX_RECORD_BYTES = 4 * 2**30  # well within the memory of a workstation
# Delayed Q updates a pair after m visits: past MAX_EPISODES it never would in any run `train` allows.
MAX_DELAYED_M = MAX_EPISODES
# ε1 is a margin on Q-values, which are sums of durations: one larger than the longest a
# sub-action may last (twin.durations.MAX_MEAN_S) is a typo, and inf never updated anything.
MAX_EPS1_S = MAX_MEAN_S


def check_run_size(episodes: int, seeds: int) -> None:
    """Refuse, before any work, a run whose per-episode records would not fit in memory."""
    if episodes > MAX_EPISODES:
        raise YumiCellError(f"--episodes must be at most {MAX_EPISODES}, got {episodes} (its records "
                            f"would need {size_text(episodes * BYTES_PER_EPISODE)} per seed)")
    needed = seeds * episodes * BYTES_PER_EPISODE
    if seeds > MAX_SEEDS:
        raise YumiCellError(f"--seeds must be at most {MAX_SEEDS}, got {seeds} (its records would "
                            f"need {size_text(needed)})")
    if needed > MAX_RECORD_BYTES:
        raise YumiCellError(f"--seeds {seeds} with --episodes {episodes} would keep {size_text(needed)} "
                            f"of per-episode records, over the limit of {size_text(MAX_RECORD_BYTES)}: "
                            f"use fewer seeds or episodes")


def check_jobs(jobs: int) -> None:
    """--jobs from 1 to MAX_JOBS."""
    if not 1 <= jobs <= MAX_JOBS:
        raise YumiCellError(f"--jobs must be 1 to {MAX_JOBS}, got {jobs}")


@dataclass(frozen=True)
class TrainingConfig:
    """One learner's settings (§5.2.1): a strategy and reward for Q-learning, m and ε1 for Delayed Q."""

    algorithm: str
    episodes: int
    strategy: str = "B-C"
    averaged_reward: bool = False
    m: int = 1
    eps1: float = 1.0
    env: str = "twin"
    # steps: the thesis' synchronous steps; event: a sub-action whenever a sub-agent is free
    # (scheduler/event_learning.py, the model-based learner only).
    dispatch: str = "steps"
    # Observations a model-based learner's prior table counts as, per (sub-agent, sub-action).
    prior_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise YumiCellError(f"unknown algorithm {self.algorithm!r}: choose one of "
                                f"{', '.join(ALGORITHMS)}")
        if self.episodes < 1:
            raise YumiCellError(f"--episodes must be at least 1, got {self.episodes}")
        if not 1 <= self.m <= MAX_DELAYED_M:
            raise YumiCellError(f"--m must be at least 1 and at most {MAX_DELAYED_M:,}, got {self.m}")
        if self.dispatch not in ("steps", "event"):
            raise YumiCellError(f"unknown dispatch {self.dispatch!r}: choose steps or event")
        if self.dispatch == "event" and self.algorithm != "model-based":
            raise YumiCellError("--dispatch event: only the model-based learner plans event-driven schedules")
        if self.env not in ENVIRONMENTS:
            raise YumiCellError(f"unknown environment {self.env!r}: choose one of {', '.join(ENVIRONMENTS)}")
        if not (self.prior_weight == 0 or 1 <= self.prior_weight <= MAX_PRIOR_WEIGHT):
            raise YumiCellError(f"--prior-weight must be 1 to {MAX_PRIOR_WEIGHT:g} observations, got {self.prior_weight:g}")
        if not 0 < self.eps1 <= MAX_EPS1_S:  # NaN fails both comparisons
            raise YumiCellError(f"--eps1 must be over 0 and at most {MAX_EPS1_S:g} s, got {self.eps1:g}")


@dataclass(frozen=True)
class SeedResult:
    """One seed's learning run and its §5.2 metrics; in the physics cell, also the cell time it
    took (simulated s), its wall time, both to the optimum, and its failures per "sub-agent sub-action"."""

    seed: int
    trace: LearningTrace
    episodes_to_optimal: int | None
    final_cycle_time: float
    final_optimal: bool
    learning_phase_time: float | None
    cell_time: float | None = None
    wall_time: float = 0.0
    failures: dict[str, int] = field(default_factory=dict)
    cell_time_to_optimal: float | None = None
    wall_time_to_optimal: float | None = None


@dataclass(frozen=True)
class CellSetting:
    """What a process needs to learn in the physics cell (cell/env.py): its product's layout,
    sub-agents and skills, the products a refill holds and what a scrapped product costs (s)."""

    layout: "Layout"
    agents: "CellAgents"
    book: "SkillBook"
    capacity: int
    failure_cost: float


# Per process: the one cell its seeds learn in (built once: compiling the scene takes seconds).
_cell_worker: dict[str, object] = {}


def start_cell_worker(setting: CellSetting | None) -> None:
    if setting is not None:
        from cell.simulation import CellSim

        _cell_worker.update(cell=CellSim(setting.layout, setting.agents), setting=setting)


def make_learner(config: TrainingConfig, mdp: AssemblyMDP, rng: np.random.Generator,
                 prior: RewardModel | None = None) -> Learner:
    if config.algorithm == "q-learning":
        return QLearner(mdp, config.episodes, rng, config.strategy, config.averaged_reward)
    if config.algorithm == "model-based":
        learner = ModelBasedLearner(mdp)
        if prior is not None:
            learner.start_from(prior, config.prior_weight)
        return learner
    return DelayedQLearner(mdp, config.m, config.eps1)


def _environment(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seed: int) -> "AssemblyEnv | CellEnv":
    """The twin's environment, or this process's physics cell (start_cell_worker) as one."""
    if config.env == "twin":
        return AssemblyEnv(mdp, rewards, seed)
    from cell.env import CellEnv

    setting: CellSetting = _cell_worker["setting"]
    return CellEnv(mdp, rewards, _cell_worker["cell"], setting.book, setting.capacity, setting.failure_cost, seed)


def learn(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seed: int,
          prior: RewardModel | None = None) -> LearningTrace:
    """One learner from scratch (or from `prior`) on a fresh environment for `config.episodes` episodes."""
    return _learn(mdp, rewards, config, seed, prior)[0]


def _learn(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seed: int,
           prior: RewardModel | None) -> tuple[LearningTrace, "AssemblyEnv | CellEnv"]:
    env_seed, learner_seed = np.random.SeedSequence(seed).generate_state(2)
    learner = make_learner(config, mdp, np.random.default_rng(int(learner_seed)), prior)
    env = _environment(mdp, rewards, config, int(env_seed))
    return run_episodes(learner, env, config.episodes), env


def _learn_events(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seed: int,
                  prior: RewardModel | None) -> tuple[LearningTrace, "EventEnvironment"]:
    """Event-driven learning: a decision whenever a sub-action ends, planned by the exact
    event-driven search on the estimates, in the event-driven twin or this process's cell."""
    from scheduler.event_learning import EventLearner, run_event_episodes

    env_seed, _ = np.random.SeedSequence(seed).generate_state(2)
    estimates = DurationEstimates(mdp)
    if prior is not None:
        estimates.start_from(prior, config.prior_weight)
    if config.env == "cell":
        from cell.env import CellEventEnv

        setting: CellSetting = _cell_worker["setting"]
        env = CellEventEnv(mdp, rewards, _cell_worker["cell"], setting.book, setting.capacity,
                           setting.failure_cost, int(env_seed))
    else:
        env = EventTwinEnv(mdp, rewards, int(env_seed))
    return run_event_episodes(EventLearner(mdp, estimates), env, rewards, config.episodes), env


def _recorded(run: "Callable[[], tuple[LearningTrace, object]]", seed: int, config: TrainingConfig,
              parts: "RecordingParts") -> tuple[LearningTrace, object]:
    """`run()` with this process's cell recorded into a part of `parts`: seed `seed`'s episodes one
    after the other on the recording's time line (cell/env.py CellProducts), each named under
    `episodes` with its cycle time."""
    from cell.env import EPISODE_SLOT_S
    from cell.recorder import recording
    from scheduler.recording import APPLICATION_ID
    from twin.rrd import record_in_memory

    cell = _cell_worker["cell"]

    def log(stream: object) -> tuple[LearningTrace, object]:
        with recording(cell, stream, time_offset=seed * config.episodes * EPISODE_SLOT_S) as recorder:
            trace, env = run()
            recorder.time_offset = 0.0
            for episode, cycle in enumerate(trace.cycle_times, start=1):
                recorder.annotate("episodes", f"seed {seed}, episode {episode}: {cycle:.2f} s",
                                  env.products.episode_start(episode))
        return trace, env

    data, (trace, env) = record_in_memory(APPLICATION_ID, log, recording_id=APPLICATION_ID)
    parts.write(seed, data)
    return trace, env


def train_seed(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seed: int,
               optimal_cycle_time: float, prior: RewardModel | None = None,
               parts: "RecordingParts | None" = None) -> SeedResult:
    """`learn`, and the §5.2 metrics of its run against the optimal cycle time; with `parts`, the
    cell's episodes recorded into a part of them."""
    started = time.perf_counter()
    learning = _learn_events if config.dispatch == "event" else _learn
    if parts is None:
        trace, env = learning(mdp, rewards, config, seed, prior)
    else:
        trace, env = _recorded(lambda: learning(mdp, rewards, config, seed, prior), seed, config, parts)
    converged_at = episodes_to_optimal(trace.greedy_cycle_times[1:], optimal_cycle_time)
    final_cycle_time = float(trace.greedy_cycle_times[-1])
    in_cell = config.env == "cell"
    to_optimal = (None, None) if not in_cell or converged_at is None else env.products.time_through(converged_at)
    return SeedResult(seed=seed, trace=trace, episodes_to_optimal=converged_at,
                      final_cycle_time=final_cycle_time,
                      final_optimal=bool(is_optimal(final_cycle_time, optimal_cycle_time)),
                      learning_phase_time=learning_phase_time(trace.cycle_times, converged_at),
                      cell_time=env.products.sim_time if in_cell else None, wall_time=time.perf_counter() - started,
                      failures={f"{agent} {name}": count for (agent, name), count in sorted(env.products.failures.items())}
                      if in_cell else {}, cell_time_to_optimal=to_optimal[0], wall_time_to_optimal=to_optimal[1])


def _train_seed_task(task: tuple) -> SeedResult:
    return train_seed(*task)


def train_seeds(mdp: AssemblyMDP, rewards: RewardModel, config: TrainingConfig, seeds: list[int],
                optimal_cycle_time: float, jobs: int = 1, label: str = "train",
                prior: RewardModel | None = None, cell: CellSetting | None = None,
                episodes: "RecordingParts | None" = None) -> list[SeedResult]:
    """`train_seed` for every seed, over at most `jobs` processes (twin.parallel), with a progress
    line on stderr; in the physics cell (`config.env`), one cell per process, built from `cell`,
    its episodes recorded into `episodes` where given."""
    return parallel_map(_train_seed_task, [(mdp, rewards, config, seed, optimal_cycle_time, prior, episodes)
                                           for seed in seeds],
                        jobs, label, "seeds", initializer=start_cell_worker if cell is not None else None,
                        initargs=(cell,))


def median_episodes(results: list[SeedResult]) -> float | None:
    """Median of the episodes to the optimal policy over seeds, a seed that never converged counting
    as infinitely many; None when that median is infinite (at least half the seeds never did)."""
    values = np.array([np.inf if r.episodes_to_optimal is None else r.episodes_to_optimal
                       for r in results])
    median = float(np.median(values))
    return None if not np.isfinite(median) else median
