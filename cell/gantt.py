"""A Gantt chart of a played schedule in a rerun recording: one row per sub-agent, each sub-action a
bar from its start to its end on the `sim_time` axis (x, seconds), coloured by product (red where it
failed), the plan's bar thin above it; an executed bar appears once it has ended, and a line marks
the viewer's current time.

Entities: `gantt/executed/<agent>` (every bar ended so far, logged at each end), `gantt/planned/<agent>`
(static), `gantt/rows` (the sub-agents' names), `gantt/now` (the cursor)."""

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from cell.recorder import TIMELINE

# Product colours (RGB), cycled: distinct at a glance, none of them the failure's red.
PRODUCT_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
                  (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
FAILED_COLOR = (214, 39, 40)
EXECUTED_ALPHA, PLANNED_ALPHA = 200, 90
# Rows per chart height: the chart is about twice as wide as tall whatever its length, so that a
# 2-D view (equal scales on both axes) shows it readable.
ROWS_PER_HEIGHT = 6.0
EXECUTED_HEIGHT, PLANNED_HEIGHT = 0.45, 0.18  # of a row
CURSOR_PERIOD_S = 0.25


@dataclass(frozen=True)
class Bar:
    """One sub-agent's part of one sub-action of one product, from `start` to `end` (simulated s)."""

    agent: str
    product: int
    sub_action: str
    start: float
    end: float
    ok: bool = True

    @property
    def label(self) -> str:
        return f"P{self.product} {self.sub_action}" + ("" if self.ok else " FAILED")


def executed_bars(steps: Iterable[dict]) -> list[Bar]:
    """The bars of a played schedule's entries (`play --json`'s `steps`) that ended."""
    return [Bar(s["agent"], s["product"], s["sub_action"], s["start"], s["end"], s["ok"])
            for s in steps if s["end"] is not None]


def planned_bars(steps: Iterable[dict], starts: dict[int, float]) -> list[Bar]:
    """The plan's bar of each entry (`planned_start`, `planned_end`), its product's plan timed from
    `starts[product]`."""
    return [Bar(s["agent"], s["product"], s["sub_action"], starts[s["product"]] + s["planned_start"],
                starts[s["product"]] + s["planned_end"]) for s in steps]


def row_pitch(length: float) -> float:
    """The height of a row in the chart's units (seconds) for a chart `length` seconds long."""
    return max(length, 1.0) / ROWS_PER_HEIGHT


def chart_bounds(agents: Sequence[str], length: float) -> tuple[list[float], list[float]]:
    """x and y ranges that show the whole chart, its row names included."""
    pitch = row_pitch(length)
    return [-0.16 * length, 1.02 * length], [-0.7 * pitch, (len(agents) - 0.1) * pitch]


def _color(bar: Bar, alpha: int) -> tuple[int, int, int, int]:
    return (*(PRODUCT_COLORS[(bar.product - 1) % len(PRODUCT_COLORS)] if bar.ok else FAILED_COLOR), alpha)


def _bars(bars: Sequence[Bar], rows: dict[str, int], pitch: float, height: float, below: float,
          alpha: int, labelled: bool) -> list:
    """Each bar a box from its start to its end (its outline, labelled) filled by a strip as thick
    as the box is tall, its round ends kept inside it (rerun draws 2-D boxes unfilled)."""
    ys = [(rows[b.agent] + below) * pitch for b in bars]
    half = height * pitch / 2
    boxes = rr.Boxes2D(mins=[[b.start, y - half] for b, y in zip(bars, ys)],
                       sizes=[[b.end - b.start, 2 * half] for b in bars], colors=[_color(b, 255) for b in bars],
                       radii=0.08 * half, labels=[b.label for b in bars] if labelled else None,
                       show_labels=labelled)
    fill = 0.6 * half
    strips = [[[b.start + min(fill, (b.end - b.start) / 2), y], [b.end - min(fill, (b.end - b.start) / 2), y]]
              for b, y in zip(bars, ys)]
    return [boxes, rr.LineStrips2D(strips, radii=fill, colors=[_color(b, alpha) for b in bars])]


def log_gantt(recording: rr.RecordingStream, agents: Sequence[str], executed: Sequence[Bar],
              planned: Sequence[Bar], length: float) -> None:
    """The chart of `executed` beside `planned` for `agents` (its rows, in order), `length` seconds long."""
    rows = {agent: k for k, agent in enumerate(agents)}
    pitch = row_pitch(length)
    recording.log("gantt/rows", rr.Points2D([[-0.07 * length, k * pitch] for k in range(len(agents))],
                                             radii=0.0, labels=list(agents), show_labels=True), static=True)
    for agent in agents:
        own = [b for b in planned if b.agent == agent]
        if own:
            recording.log(f"gantt/planned/{agent}",
                          *_bars(own, rows, pitch, PLANNED_HEIGHT, -0.4, PLANNED_ALPHA, labelled=False), static=True)
        done: list[Bar] = []
        for bar in sorted((b for b in executed if b.agent == agent), key=lambda b: b.end):
            done.append(bar)
            recording.set_time(TIMELINE, duration=bar.end)
            recording.log(f"gantt/executed/{agent}", *_bars(done, rows, pitch, EXECUTED_HEIGHT, 0.0, EXECUTED_ALPHA, True))
    top, bottom = -0.6 * pitch, (len(agents) - 0.3) * pitch
    times = np.arange(0.0, length + CURSOR_PERIOD_S, CURSOR_PERIOD_S)
    strips = np.stack([np.stack([times, np.full_like(times, top)], axis=1),
                       np.stack([times, np.full_like(times, bottom)], axis=1)], axis=1)  # (frames, 2, 2)
    recording.send_columns("gantt/now", indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                           columns=rr.LineStrips2D.columns(strips=strips.tolist()).partition([1] * times.size))
