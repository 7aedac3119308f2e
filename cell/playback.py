"""Playback of a schedule in the simulated cell: product after product, each step's sub-actions
started at once (the robot's in physics, the two arms concurrently; the human's kinematically) and
the next step started when all have ended (the thesis' synchronous model, §4.4). Every sub-action is
checked as in calibration; at the end of each cycle the product must be assembled and in the box.

The schedule comes as plain data (one mapping sub-agent → sub-action per step): the cell never
knows how it was chosen.
"""

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from cell.executor import Execution, execute_step, result_problem
from cell.recorder import PoseRecorder
from cell.simulation import CellSim
from cell.subactions import SkillBook

# The piece that stands in the box and carries the rest of a finished product (its result at
# `box.slot` names it); a product is in the box when every piece of it lies inside the box's walls.
BOX_FRAME = "box.slot"


@dataclass(frozen=True)
class PlannedStep:
    """One step of the schedule: who does what, how long the plan expects, and the human sub-agents'
    drawn durations for each product (product number → sub-agent → seconds): a human has no physics."""

    assignment: dict[str, str]
    planned: float
    human_seconds: dict[int, dict[str, float]] = field(default_factory=dict)


@dataclass
class PlayedProduct:
    """One product's cycle: its steps' executions, when it started and ended, and its checks."""

    product: int
    start: float
    end: float = 0.0
    steps: list[list[Execution]] = field(default_factory=list)
    complete: bool = False
    in_box: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def cycle_time(self) -> float:
        return self.end - self.start

    @property
    def ok(self) -> bool:
        return self.complete and self.in_box and all(e.ok for step in self.steps for e in step)

    @property
    def verdict(self) -> str:
        return "complete, in the box" if self.ok else "; ".join(self.problems) or "a step failed"

    def wait_times(self, agents: list[str]) -> dict[str, float]:
        """Per sub-agent, the part of the cycle it was not doing a sub-action of its own."""
        busy = {agent: 0.0 for agent in agents}
        for step in self.steps:
            for execution in step:
                if execution.duration is not None:
                    busy[execution.agent] = busy.get(execution.agent, 0.0) + execution.duration
        return {agent: self.cycle_time - seconds for agent, seconds in busy.items()}


def _product_check(cell: CellSim, book: SkillBook, product: PlayedProduct) -> None:
    """Whether every attachment the cycle's sub-actions made still holds (complete) and the product
    stands in its slot with all its pieces inside the box's walls (in the box)."""
    number = product.product
    done = [(e.sub_action, e.agent) for step in product.steps for e in step if e.ok]
    anchor = None
    for name, agent in dict.fromkeys(done):
        for result in book.sub_action(name).results:
            problem = result_problem(cell, book, result, number, agent, place=False)
            if problem is not None:
                product.problems.append(problem[1])
            if result.at == BOX_FRAME:
                anchor = (result, agent)
    product.complete = not product.problems and len(done) == sum(len(step) for step in product.steps)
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


def _annotate(recorder: PoseRecorder, execution: Execution, step: int, planned: float) -> None:
    """Each sub-agent's timeline: what it starts, and how it ended."""
    entity = f"agents/{execution.agent}"
    recorder.annotate(entity, f"product {execution.product} step {step}: {execution.sub_action}", execution.start)
    verdict = "done" if execution.ok else f"FAILED ({execution.cause}: {execution.detail})"
    recorder.annotate(entity, f"{execution.sub_action} {verdict} after {execution.duration or 0.0:.2f} s "
                              f"(planned step {planned:.2f} s)", execution.end if execution.end is not None
                      else execution.start)


def play(cell: CellSim, book: SkillBook, steps: list[PlannedStep], products: list[int],
         agents: list[str], recorder: PoseRecorder | None = None,
         progress: bool = True) -> list[PlayedProduct]:
    """Play the schedule once per product (product k from warehouse cells k); a failed step ends
    its product's cycle (what follows would start from a WIP that is not there)."""
    cell.recorder = recorder
    played = []
    started = time.perf_counter()
    try:
        for product_number in products:
            product = PlayedProduct(product_number, cell.data.time)
            for index, step in enumerate(steps, start=1):
                if progress:
                    print(f"\rplay: product {product_number} step {index}/{len(steps)} "
                          f"(simulated {cell.data.time:.1f} s, wall {time.perf_counter() - started:.0f} s)",
                          end="", file=sys.stderr, flush=True)
                executions = execute_step(cell, book, step.assignment, product_number,
                                          step.human_seconds.get(product_number))
                product.steps.append(executions)
                if recorder is not None:
                    for execution in executions:
                        _annotate(recorder, execution, index, step.planned)
                    recorder.log_scalar("steps/planned", step.planned, cell.data.time)
                    recorder.log_scalar("steps/executed", max(e.duration or 0.0 for e in executions), cell.data.time)
                if not all(e.ok for e in executions):
                    break
            product.end = cell.data.time
            _product_check(cell, book, product)
            if recorder is not None:
                recorder.log_scalar("products/cycle_time", product.cycle_time, product.end)
                for agent, wait in product.wait_times(agents).items():
                    recorder.log_scalar(f"products/wait/{agent}", wait, product.end)
                recorder.annotate("products", f"product {product_number}: {product.cycle_time:.2f} s, "
                                              f"{product.verdict}", product.end)
            played.append(product)
    finally:
        cell.recorder = None
        if recorder is not None:
            recorder.flush()
        if progress:
            print(file=sys.stderr)
    return played
