"""Benchmark of a playback: `yumi-cell play` of the shaker's calibrated plan for 6 products with the
recording on, simulated time against wall time (the issue's target: at least 5 times faster than
real time), measured in one run, with each product's executed and planned cycle time; by default
both the synchronous plan (`--dispatch steps`) and the event-driven one (`--dispatch event`), the
same seed drawing the human's durations, and the executed cycle times of the two side by side.

    PYTHONPATH=. python3 scripts/bench_playback.py                    # both, 6 products each
    PYTHONPATH=. python3 scripts/bench_playback.py --dispatch steps --products 2

Each playback's wall time is split as `bench_calibration.py --breakdown` splits it: MuJoCo's steps,
mink's IK and the rest, with the ratio wall time / MuJoCo step time (issue 18: at most 1.5x).

Progress is printed by the playback on stderr.
"""

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

import mink
import mujoco

from bench_calibration import timed_calls  # scripts/, this script's folder
from scheduler.cli import main as yumi_cell

ASSETS = Path(__file__).resolve().parents[1] / "assets"
TARGET_RATIO = 5.0
TARGET_STEP_RATIO = 1.5
# Wall time inside MuJoCo's steps and mink's IK, wrapped where the cell calls them (both are looked
# up per call), for the split of each playback's wall time.
SPENT = {"physics": 0.0, "ik": 0.0}


def play(dispatch: str, products: int) -> tuple[int, dict, float]:
    """One playback: its exit code, its JSON and the recording's size (MB); SPENT counts from zero."""
    SPENT.update(physics=0.0, ik=0.0)
    with tempfile.TemporaryDirectory(prefix="yumi-cell-bench-") as folder:
        recording = Path(folder) / "playback.rrd"
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            code = yumi_cell(["play", str(ASSETS / "products" / "shaker" / "workflow.drawio"), "--durations",
                              str(ASSETS / "products" / "shaker" / "calibrated.toml"), "--products", str(products),
                              "--dispatch", dispatch, "--rrd", str(recording), "--json"])
        size_mb = recording.stat().st_size / 1e6 if recording.exists() else 0.0
    return code, json.loads(printed.getvalue()), size_mb


def report(dispatch: str, code: int, result: dict, size_mb: float) -> None:
    print(f"--dispatch {dispatch}")
    print(f"{'product':<9}{'cycle s':>9}{'planned s':>11}{'sub-actions ok':>16}")
    for product, cycle_time in enumerate(result["cycle_times"], start=1):
        runs = [s for s in result["steps"] if s["product"] == product]
        print(f"{product:<9}{cycle_time:>9.2f}{result['planned_cycle_time']:>11.2f}"
              f"{sum(s['ok'] for s in runs):>12}/{len(runs)}")
    ratio = result["sim_time"] / result["wall_time"]
    print(f"{result['completed']}/{result['products']} completed, {result['in_box']} in the box (exit {code}); "
          f"simulated {result['sim_time']:.1f} s in {result['wall_time']:.1f} s wall with the recording on "
          f"({size_mb:.1f} MB): {ratio:.1f}x real time ({'meets' if ratio >= TARGET_RATIO else 'below'} the "
          f"{TARGET_RATIO:.0f}x target)")
    wall = result["wall_time"]
    shares = {"MuJoCo steps": SPENT["physics"], "mink IK": SPENT["ik"],
              "everything else": wall - SPENT["physics"] - SPENT["ik"]}
    print("  " + ", ".join(f"{name} {seconds:.1f} s ({100 * seconds / wall:.1f} %)" for name, seconds in shares.items()))
    print(f"  wall time / MuJoCo step time: {wall / SPENT['physics']:.2f}x "
          f"({'meets' if wall <= TARGET_STEP_RATIO * SPENT['physics'] else 'above'} the {TARGET_STEP_RATIO}x target)\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--products", type=int, default=6)
    parser.add_argument("--dispatch", choices=("steps", "event", "both"), default="both")
    args = parser.parse_args()
    mujoco.mj_step = timed_calls(mujoco.mj_step, SPENT, "physics")
    mink.solve_ik = timed_calls(mink.solve_ik, SPENT, "ik")
    dispatches = ("steps", "event") if args.dispatch == "both" else (args.dispatch,)
    results = {}
    for dispatch in dispatches:
        code, result, size_mb = play(dispatch, args.products)
        report(dispatch, code, result, size_mb)
        results[dispatch] = result
    if len(results) == 2:
        steps, event = (sum(results[d]["cycle_times"]) / args.products for d in dispatches)
        planned = [results[d]["planned_cycle_time"] for d in dispatches]
        print(f"mean executed cycle time: synchronous {steps:.2f} s, event-driven {event:.2f} s "
              f"({100 * (event / steps - 1):+.1f} %); planned {planned[0]:.2f} s and {planned[1]:.2f} s "
              f"({100 * (planned[1] / planned[0] - 1):+.1f} %)")


if __name__ == "__main__":
    main()
