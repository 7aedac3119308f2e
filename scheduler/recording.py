"""Per-episode learning curves of `yumi-cell train --rrd` as rerun time series, one entity per seed."""

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scheduler.experiments import MAX_SEEDS, SeedResult
from scheduler.metrics import moving_average, regret
from twin.atomic import PathArg, atomic_outputs
from twin.rrd import RecordingParts, merge_recordings, record_in_memory, write_recording

APPLICATION_ID = "yumi_cell_train"  # rerun application ids may not contain dots


def log_learning_curves(recording: rr.RecordingStream, results: list[SeedResult],
                        optimal_cycle_time: float, with_cell: bool = False) -> None:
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
    recording.send_blueprint(curves_blueprint(
        {title: [f"seed_{r.seed}/{name}" for r in results] for name, title in CURVE_TITLES.items()}, "episode",
        with_cell))


def curves_blueprint(views: dict[str, list[str]], timeline: str, with_cell: bool = False) -> rrb.Blueprint:
    """What a recording of curves opens on: one plot per title of `views`, of its entities, in a grid,
    on `timeline` (the other panels shut); `with_cell`, the 3-D view of the cell's episodes beside it."""
    grid = rrb.Grid(*(rrb.TimeSeriesView(name=title, origin="/", contents=entities) for title, entities in views.items()))
    if with_cell:
        from cell.blueprints import cell_view

        grid = rrb.Horizontal(cell_view(), rrb.Vertical(grid, rrb.TextLogView(name="Episodes", origin="episodes"),
                                                        row_shares=[3, 1]), column_shares=[1, 1])
    return rrb.Blueprint(grid, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="expanded" if with_cell else "collapsed",
                                       timeline="sim_time" if with_cell else timeline))


CURVE_TITLES = {"total_reward": "Total reward per episode", "total_reward_moving_average": "Total reward, 10-episode mean",
                "regret": "Regret (s, eq. 5.9)", "human_wait": "Human wait (s)", "robot_wait": "Robot wait (s)"}


def write_learning_curves(path: PathArg, results: list[SeedResult], optimal_cycle_time: float,
                          inputs: Sequence[PathArg] = (), episodes: RecordingParts | None = None) -> None:
    """The learning curves as a recording at `path`, written atomically; `path` may not be an input.
    With `episodes` (each seed's episodes recorded in the cell, a part each), merged with them."""
    with atomic_outputs([path], inputs) as (output,):
        if episodes is None:
            write_recording(output, APPLICATION_ID,
                            lambda recording: log_learning_curves(recording, results, optimal_cycle_time))
            return
        data, _ = record_in_memory(APPLICATION_ID, lambda recording: log_learning_curves(
            recording, results, optimal_cycle_time, with_cell=True), recording_id=APPLICATION_ID)
        episodes.write(len(episodes.paths()) + MAX_SEEDS, data)
        merge_recordings(episodes.paths(), output)
