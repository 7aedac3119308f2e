"""Per-episode learning curves of `yumi-cell train --rrd` as rerun time series, one entity per seed."""

from collections.abc import Sequence

import numpy as np
import rerun as rr

from scheduler.experiments import SeedResult
from scheduler.metrics import moving_average, regret
from twin.atomic import PathArg, atomic_outputs
from twin.rrd import write_recording

APPLICATION_ID = "yumi_cell_train"  # rerun application ids may not contain dots


def log_learning_curves(recording: rr.RecordingStream, results: list[SeedResult],
                        optimal_cycle_time: float) -> None:
    """Total reward, its 10-episode moving average, regret (eq. 5.9) and the human and robot wait
    times per episode under `seed_<k>/`, on the `episode` timeline (1-based)."""
    for result in results:
        trace = result.trace
        episodes = np.arange(1, trace.total_rewards.size + 1)
        series = {
            "total_reward": trace.total_rewards,
            "total_reward_moving_average": moving_average(trace.total_rewards),
            # π_k acts in episode k: the greedy policy after episode k − 1.
            "regret": regret(trace.greedy_cycle_times[:-1], optimal_cycle_time),
            "human_wait": trace.human_waits,
            "robot_wait": trace.robot_waits,
        }
        for name, values in series.items():
            recording.send_columns(f"seed_{result.seed}/{name}",
                                   indexes=[rr.TimeColumn("episode", sequence=episodes)],
                                   columns=rr.Scalars.columns(scalars=values))


def write_learning_curves(path: PathArg, results: list[SeedResult], optimal_cycle_time: float,
                          inputs: Sequence[PathArg] = ()) -> None:
    """The learning curves as a recording at `path`, written atomically; `path` may not be an input."""
    with atomic_outputs([path], inputs) as (output,):
        write_recording(output, APPLICATION_ID,
                        lambda recording: log_learning_curves(recording, results, optimal_cycle_time))
