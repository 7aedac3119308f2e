"""Benchmark of a whole duration calibration: every robot run of a product's skills file in the given
warehouse cells, over worker processes, with simulated time, wall time, how much of it MuJoCo's own
steps take (issue 18's measure: wall time at most 1.5 times MuJoCo's step time; 1.0 is the limit),
and the per-row table.

    PYTHONPATH=. python3 scripts/bench_calibration.py                 # the shaker, every cell, 2 jobs
    PYTHONPATH=. python3 scripts/bench_calibration.py --cells 1 --jobs 1 --runs-per-cell 2 --product NAME
    PYTHONPATH=. python3 scripts/bench_calibration.py --breakdown     # one process: where the time goes

Progress is printed by `run_calibration` on stderr.
"""

import argparse
import os
import time
from collections.abc import Callable

import mink
import mujoco

from cell.calibration import RunResult, calibration_tasks, reference_means, run_calibration, summarise
from cell.commands import _cell_list
from cell.product import Product, load_product

# Issue 18: the wall time at most this many times MuJoCo's own step time.
TARGET_STEP_RATIO = 1.5


def bench(product: Product, cells: list[int], runs_per_cell: int, jobs: int) -> tuple[list[RunResult], float]:
    """Run the calibration; the results and the wall time (s)."""
    tasks = calibration_tasks(product.mdp, product.agents, product.skills.robot_runs(), cells, runs_per_cell,
                              (0.0, 0.0), 0)
    return run_calibration(product.layout, product.agents, product.skills, tasks, jobs)


def timed_calls(function: Callable, spent: dict[str, float], key: str) -> Callable:
    """`function`, with the wall time of every call added to `spent[key]` (both benchmarks' split)."""
    def timed(*args: object, **kwargs: object) -> object:
        started = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - started
    return timed


def breakdown(product: Product, cells: list[int], runs_per_cell: int) -> None:
    """One process: its wall time split into MuJoCo's steps (the timed parts, the setup and the
    settling), mink's IK (the skills' planning) and the rest (the controllers at the control rate,
    the checks, the press fits and threads, the human, the planning's collision checks)."""
    spent = {"physics": 0.0, "ik": 0.0}
    # Wrapped where the cell calls them: `mujoco.mj_step` and `mink.solve_ik` are looked up per call.
    mujoco.mj_step = timed_calls(mujoco.mj_step, spent, "physics")
    mink.solve_ik = timed_calls(mink.solve_ik, spent, "ik")
    results, wall_time = bench(product, cells, runs_per_cell, 1)
    sim_time = sum(r.sim_time for r in results)
    rest = wall_time - spent["physics"] - spent["ik"]
    print(f"one process, {len(results)} runs: {sim_time:.1f} s of timed simulation in {wall_time:.1f} s wall "
          f"({sim_time / wall_time:.1f}x)")
    for name, seconds in (("MuJoCo steps (timed, setup and settling)", spent["physics"]),
                          ("mink IK (planning the moves and lines)", spent["ik"]), ("everything else", rest)):
        print(f"  {name:<42}{seconds:>8.1f} s  {100 * seconds / wall_time:>5.1f} %")
    # Issue 18's measure: what the whole costs over what MuJoCo itself needs (1.0x is the physical limit).
    print(f"wall time / MuJoCo step time: {wall_time / spent['physics']:.2f}x "
          f"({'meets' if wall_time <= TARGET_STEP_RATIO * spent['physics'] else 'above'} the "
          f"{TARGET_STEP_RATIO}x target)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--product", default=None, metavar="NAME|DIR", help="the product (default: the shaker)")
    parser.add_argument("--cells", type=_cell_list, default=None, metavar="LIST", help="default: every cell")
    parser.add_argument("--runs-per-cell", type=int, default=1, metavar="N")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--breakdown", action="store_true",
                        help="one process, with its wall time split into physics, IK and the rest")
    args = parser.parse_args()
    product = load_product(args.product)
    args.cells = args.cells or list(range(1, product.layout.max_products + 1))
    if args.breakdown:
        breakdown(product, args.cells, args.runs_per_cell)
        return
    results, wall_time = bench(product, args.cells, args.runs_per_cell, args.jobs)
    # Only the timed executions count: the untimed human setup and settling are extra work.
    sim_time = sum(r.sim_time for r in results)
    thesis = reference_means(product.reference)
    print(f"{'sub-action':<20}{'agent':<7}{'runs':>5}{'ok':>4}{'mean s':>9}{'min s':>8}{'max s':>8}"
          f"{'reference s':>12}{'ratio':>7}")
    for row in summarise(results):
        reference = thesis.get((row.sub_action, row.agent))
        if row.durations:
            numbers = f"{row.mean:9.3f}{min(row.durations):8.3f}{max(row.durations):8.3f}"
            ratio = f"{row.mean / reference:7.2f}" if reference else f"{'-':>7}"
        else:
            numbers, ratio = f"{'-':>9}{'-':>8}{'-':>8}", f"{'-':>7}"
        print(f"{row.sub_action:<20}{row.agent:<7}{row.runs:>5}{len(row.durations):>4}{numbers}"
              f"{reference if reference is not None else '-':>12}{ratio}")
        for failure in row.failures:
            print(f"    cell {failure['cell']} run {failure['run'] + 1}: {failure['cause']}: {failure['detail']}")
    print(f"{len(results)} runs in cells {','.join(map(str, args.cells))}, {args.jobs} job(s) on "
          f"{os.cpu_count()} CPUs: simulated {sim_time:.1f} s in {wall_time:.1f} s wall, "
          f"{sim_time / wall_time:.1f}x real time")
    # Everything the physics simulated: the human setup that brings each run to its WIP, and the
    # settling, are simulated as fully as the timed part.
    total = sum(r.total_sim_time for r in results)
    print(f"with the untimed setup and settling: simulated {total:.1f} s, {total / wall_time:.1f}x real time")
    # What MuJoCo's own steps allow in the timed parts (the breakdown splits the whole wall time).
    physics_wall = sum(r.physics_wall for r in results)
    if physics_wall > 0:
        print(f"physics alone: {physics_wall:.1f} s of MuJoCo steps for {sim_time:.1f} s simulated, "
              f"{sim_time / physics_wall:.1f}x real time per process")

if __name__ == "__main__":
    main()
