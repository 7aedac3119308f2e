"""Benchmark of a playback: `yumi-cell play` of the shaker's calibrated plan for 6 products with the
recording on, simulated time against wall time (the issue's target: at least 5 times faster than
real time), measured in one run, with each product's executed and planned cycle time.

    PYTHONPATH=. python3 scripts/bench_playback.py              # 6 products
    PYTHONPATH=. python3 scripts/bench_playback.py --products 2

Progress is printed by the playback on stderr.
"""

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

from scheduler.cli import main as yumi_cell

ASSETS = Path(__file__).resolve().parents[1] / "assets"
TARGET_RATIO = 5.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--products", type=int, default=6)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="yumi-cell-bench-") as folder:
        recording = Path(folder) / "playback.rrd"
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            code = yumi_cell(["play", str(ASSETS / "workflows" / "shaker.drawio"), "--durations",
                              str(ASSETS / "durations" / "calibrated.toml"), "--products", str(args.products),
                              "--rrd", str(recording), "--json"])
        size_mb = recording.stat().st_size / 1e6 if recording.exists() else 0.0
    result = json.loads(printed.getvalue())
    print(f"{'product':<9}{'cycle s':>9}{'planned s':>11}{'steps ok':>10}")
    for product, cycle_time in enumerate(result["cycle_times"], start=1):
        steps = [s for s in result["steps"] if s["product"] == product]
        print(f"{product:<9}{cycle_time:>9.2f}{result['planned_cycle_time']:>11.2f}"
              f"{sum(s['ok'] for s in steps):>6}/{len(steps)}")
    ratio = result["sim_time"] / result["wall_time"]
    print(f"{result['completed']}/{result['products']} completed, {result['in_box']} in the box (exit {code}); "
          f"simulated {result['sim_time']:.1f} s in {result['wall_time']:.1f} s wall with the recording on "
          f"({size_mb:.1f} MB): {ratio:.1f}x real time ({'meets' if ratio >= TARGET_RATIO else 'below'} the "
          f"{TARGET_RATIO:.0f}x target)")


if __name__ == "__main__":
    main()
