"""What a person sees on opening a recording of the cell (rerun blueprints, sent with the data): the
3-D view large, its camera on the cell (cell/camera.py), and beside it what the command is about."""

from collections.abc import Sequence

import rerun.blueprint as rrb

from cell.camera import CELL_VIEW
from cell.gantt import chart_bounds
from cell.recorder import TIMELINE


def cell_view() -> rrb.Spatial3DView:
    """The cell from the human's side, as the video shows it (the robot's collision shapes left out)."""
    return rrb.Spatial3DView(name="Cell", origin="/", contents=["cell/**"], line_grid=False,
                             eye_controls=rrb.EyeControls3D(position=CELL_VIEW.eye().tolist(),
                                                            look_target=list(CELL_VIEW.look_at), eye_up=[0, 0, 1]))


def _panels() -> list:
    """The time panel open on simulated time (a recording is watched by playing it); the others shut."""
    return [rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="expanded", timeline=TIMELINE)]


def playback_blueprint(agents: Sequence[str], length: float) -> rrb.Blueprint:
    """`play`: the cell beside the Gantt chart (cell/gantt.py) of a schedule `length` s long; below,
    each product's cycle time (planned beside executed) and each sub-agent's wait, and the log."""
    x_range, y_range = chart_bounds(agents, length)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                cell_view(),
                rrb.Spatial2DView(name="Who does what, when (s)", origin="gantt",
                                  visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range)),
                column_shares=[3, 2]),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="Cycle time per product (s)", origin="products",
                                   contents=["$origin/cycle_time", "$origin/planned_cycle_time"]),
                rrb.TimeSeriesView(name="Wait per product (s)", origin="products/wait"),
                rrb.TextLogView(name="Sub-agents", origin="agents"),
                column_shares=[1, 1, 1]),
            row_shares=[3, 1]),
        *_panels())


def calibration_blueprint() -> rrb.Blueprint:
    """`calibrate`: the cell beside the table of every run's result, and the runs' log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            cell_view(),
            rrb.Vertical(rrb.TextDocumentView(name="Runs", origin="summary"),
                         rrb.TextLogView(name="Log", contents=["runs/**", "agents/**"]), row_shares=[2, 1]),
            column_shares=[3, 2]),
        *_panels())
