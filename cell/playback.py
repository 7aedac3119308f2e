"""Playback of a schedule in the simulated cell: product after product, each sub-action started as
soon as the sub-actions it waits for have ended (the robot's in physics, the two arms concurrently;
the human's kinematically). A synchronous schedule (thesis §4.4) waits for the whole previous step;
an event-driven one, for what completed its inputs and for its sub-agents' previous sub-action.
Every sub-action is checked as in calibration; at the end of each cycle the product must be
assembled and in the box.

The schedule comes as plain data: the cell never knows how it was chosen.
"""

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from cell.executor import Execution, Job, execute_jobs, result_problem, sub_action_groups
from cell.layout import BOX_SLOT
from cell.recorder import PoseRecorder, recording
from cell.simulation import CellSim
from cell.subactions import SkillBook

# The piece that stands in the box and carries the rest of a finished product (its result at
# `box.slot` names it); a product is in the box when every piece of it lies inside the box's walls.
BOX_FRAME = BOX_SLOT


@dataclass(frozen=True)
class PlannedJob:
    """One sub-action of the schedule: who does it, the jobs (indices) it waits for, where the plan
    puts it (start and end in the cycle, s), how it is named in the recording, and the human's drawn
    duration for each product (product number → seconds): a human has no physics."""

    sub_action: str
    agents: tuple[str, ...]
    after: tuple[int, ...]
    planned_start: float
    planned_end: float
    label: str
    human_seconds: dict[int, float] = field(default_factory=dict)
    # In a schedule of several products at once: the product it works on, and the jobs it waits to
    # see started (one whose start frees the fixture it takes).
    product: int | None = None
    after_start: tuple[int, ...] = ()


@dataclass(frozen=True)
class PlannedStep:
    """One synchronous step: who does what, how long the plan expects, and the human sub-agents'
    drawn durations for each product (product number → sub-agent → seconds)."""

    assignment: dict[str, str]
    planned: float
    human_seconds: dict[int, dict[str, float]] = field(default_factory=dict)


def jobs_of_steps(steps: list[PlannedStep]) -> list[PlannedJob]:
    """Synchronous steps as jobs: each of a step's sub-actions (an arm pair given one sub-action does
    it together) waits for every sub-action of the step before."""
    jobs: list[PlannedJob] = []
    previous: tuple[int, ...] = ()
    start = 0.0
    for number, step in enumerate(steps, start=1):
        first = len(jobs)
        for name, agents in sub_action_groups(step.assignment).items():
            seconds = {product: next((by_agent[a] for a in agents if a in by_agent), None)
                       for product, by_agent in step.human_seconds.items()}
            jobs.append(PlannedJob(name, agents, previous, start, start + step.planned, f"step {number}",
                                   {p: s for p, s in seconds.items() if s is not None}))
        previous = tuple(range(first, len(jobs)))
        start += step.planned
    return jobs


@dataclass
class PlayedProduct:
    """One product's cycle: each job's executions (none for a job that never started: what it
    waited for failed), when it started and ended, and its checks."""

    product: int
    start: float
    end: float = 0.0
    jobs: list[list[Execution]] = field(default_factory=list)
    complete: bool = False
    in_box: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def executions(self) -> list[Execution]:
        return [e for job in self.jobs for e in job]

    @property
    def cycle_time(self) -> float:
        return self.end - self.start

    @property
    def every_job_done(self) -> bool:
        """Every sub-action of the schedule started and ended well."""
        return all(job and all(e.ok for e in job) for job in self.jobs)

    @property
    def ok(self) -> bool:
        return self.complete and self.in_box and self.every_job_done

    @property
    def verdict(self) -> str:
        return "complete, in the box" if self.ok else "; ".join(self.problems) or "a step failed"

    def wait_times(self, agents: list[str]) -> dict[str, float]:
        """Per sub-agent, the part of the cycle it was not doing a sub-action of its own."""
        busy = {agent: 0.0 for agent in agents}
        for execution in self.executions:
            if execution.duration is not None:
                busy[execution.agent] = busy.get(execution.agent, 0.0) + execution.duration
        return {agent: self.cycle_time - seconds for agent, seconds in busy.items()}


def _product_check(cell: CellSim, book: SkillBook, product: PlayedProduct) -> None:
    """Whether every attachment the cycle's sub-actions made still holds (complete) and the product
    stands in its slot with all its pieces inside the box's walls (in the box)."""
    number = product.product
    done = [(e.sub_action, e.agent) for e in product.executions if e.ok]
    anchor = None
    for name, agent in dict.fromkeys(done):
        for result in book.sub_action(name).results:
            problem = result_problem(cell, book, result, number, agent, place=False)
            if problem is not None:
                product.problems.append(problem[1])
            if result.at == BOX_FRAME:
                anchor = (result, agent)
    product.complete = not product.problems and product.every_job_done
    if anchor is None:
        product.problems.append(f"no sub-action put it at {BOX_FRAME}")
        return
    result, agent = anchor
    problem = result_problem(cell, book, result, number, agent)
    if problem is not None:
        product.problems.append(problem[1])
        return
    box = cell.layout.box
    low, high = box.center - box.size[:2] / 2 + box.wall, box.center + box.size[:2] / 2 - box.wall
    for part in sorted(cell.assembly.group(cell.piece_body(result.piece, number, agent))):
        xy = cell.data.xpos[part][:2]
        if np.any(xy < low) or np.any(xy > high):
            product.problems.append(f"{cell.model.body(part).name} is outside the box")
    product.in_box = not product.problems


def _annotate(recorder: PoseRecorder, execution: Execution, job: PlannedJob) -> None:
    """Each sub-agent's timeline: what it starts, and how it ended."""
    entity = f"agents/{execution.agent}"
    recorder.annotate(entity, f"product {execution.product} {job.label}: {execution.sub_action}", execution.start)
    recorder.annotate(entity, f"{execution.sub_action} {execution.verdict} after {execution.duration or 0.0:.2f} s "
                              f"(planned {job.planned_end - job.planned_start:.2f} s)",
                      execution.end if execution.end is not None else execution.start)


def _record_product(recorder: PoseRecorder, product: PlayedProduct, jobs: list[PlannedJob],
                    agents: list[str]) -> None:
    """A product's timeline entries, its sub-actions' planned and executed durations, its cycle and
    wait times (`jobs`: its planned jobs, as `product.jobs` holds their executions)."""
    for job, executions in zip(jobs, product.jobs):
        for execution in executions:
            _annotate(recorder, execution, job)
        if executions and executions[0].end is not None:
            recorder.log_scalar("sub_actions/planned", job.planned_end - job.planned_start, executions[0].end)
            recorder.log_scalar("sub_actions/executed", max(e.duration or 0.0 for e in executions),
                                executions[0].end)
    recorder.log_scalar("products/cycle_time", product.cycle_time, product.end)
    recorder.log_scalar("products/planned_cycle_time",
                        max(j.planned_end for j in jobs) - min(j.planned_start for j in jobs), product.end)
    for agent, wait in product.wait_times(agents).items():
        recorder.log_scalar(f"products/wait/{agent}", wait, product.end)
    recorder.annotate("products", f"product {product.product}: {product.cycle_time:.2f} s, {product.verdict}",
                      product.end)


def style_product_series(recording: rr.RecordingStream, agents: list[str]) -> None:
    """The products' cycle and wait times as points, one per product (a line needs two of them)."""
    for entity in ("products/cycle_time", "products/planned_cycle_time", *(f"products/wait/{a}" for a in agents)):
        recording.log(entity, rr.SeriesPoints(markers="circle", marker_sizes=4.0), static=True)


def play(cell: CellSim, book: SkillBook, jobs: list[PlannedJob], products: list[int],
         agents: list[str], stream: rr.RecordingStream | None = None,
         progress: bool = True) -> list[PlayedProduct]:
    """Play the schedule once per product (product k from warehouse cells k), recorded into
    `stream`; a failed sub-action ends what waits for it, and the cycle ends when nothing runs any
    more."""
    played = []
    started = time.perf_counter()
    with recording(cell, stream) as recorder, _progress_line(progress):
        for product_number in products:
            if progress:
                print(f"\rplay: product {product_number} of {len(products)} (simulated {cell.data.time:.1f} s, "
                      f"wall {time.perf_counter() - started:.0f} s)", end="", file=sys.stderr, flush=True)
            product = PlayedProduct(product_number, cell.data.time)
            product.jobs = execute_jobs(cell, book, [
                Job(job.sub_action, job.agents, job.after, job.human_seconds.get(product_number))
                for job in jobs], product_number, on_start=lambda index, executions: _filmed(cell, executions))
            product.end = cell.data.time
            _product_check(cell, book, product)
            if recorder is not None:
                _record_product(recorder, product, jobs, agents)
            played.append(product)
    return played


def play_together(cell: CellSim, book: SkillBook, jobs: list[PlannedJob], agents: list[str],
                  stream: rr.RecordingStream | None = None, progress: bool = True) -> list[PlayedProduct]:
    """Play a schedule of several products at once (each job of its own `product`), recorded into
    `stream`: every job as soon as what it waits for, in its product and across them (a sub-agent's
    previous job, a fixture's previous holder), has ended; each product checked once all have."""
    started = time.perf_counter()

    def begun(index: int, executions: list[Execution]) -> None:
        _filmed(cell, executions)
        if progress:
            print(f"\rplay: {index + 1} of {len(jobs)} sub-actions started (product {jobs[index].product}; "
                  f"simulated {cell.data.time:.1f} s, wall {time.perf_counter() - started:.0f} s)", end="",
                  file=sys.stderr, flush=True)

    with recording(cell, stream) as recorder, _progress_line(progress):
        executions = execute_jobs(cell, book, [
            Job(job.sub_action, job.agents, job.after, job.human_seconds.get(job.product), job.product,
                job.after_start) for job in jobs], None, on_start=begun)
        played = []
        for number in sorted({job.product for job in jobs}):
            own = [k for k, job in enumerate(jobs) if job.product == number]
            ran = [e for k in own for e in executions[k]]
            product = PlayedProduct(number, min((e.start for e in ran), default=cell.data.time),
                                    jobs=[executions[k] for k in own])
            product.end = max((e.end for e in ran if e.end is not None), default=product.start)
            _product_check(cell, book, product)
            if recorder is not None:
                _record_product(recorder, product, [jobs[k] for k in own], agents)
            played.append(product)
    return played


def _filmed(cell: CellSim, executions: list[Execution]) -> None:
    """The videos and pictures being made follow each job that starts."""
    for camera in cell.cameras:
        camera.follow(executions)


@contextmanager
def _progress_line(shown: bool) -> Iterator[None]:
    """The progress line on stderr ends (a newline) however the playback ends."""
    try:
        yield
    finally:
        if shown:
            print(file=sys.stderr)
