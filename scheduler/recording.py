"""Per-episode learning curves of `yumi-cell train --rrd` as rerun time series, one entity per seed."""

import os

import numpy as np
import rerun as rr

from scheduler.experiments import SeedResult
from scheduler.metrics import moving_average, regret
from twin.atomic import atomic_path

APPLICATION_ID = "yumi_cell_train"  # rerun application ids may not contain dots


def write_learning_curves(path: str | os.PathLike[str], results: list[SeedResult],
                          optimal_cycle_time: float) -> None:
    """Total reward, its 10-episode moving average, regret (eq. 5.9) and the human and robot wait
    times per episode under `seed_<k>/`, on the `episode` timeline (1-based)."""
    with atomic_path(path) as tmp:
        recording = rr.RecordingStream(APPLICATION_ID)
        recording.save(tmp)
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
        recording.flush()
        recording.disconnect()
