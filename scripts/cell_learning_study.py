"""Learning in the physics cell (issue 19): the model-based learner's episodes, cell time and wall
time to the optimum in the cell (`train --env cell`, one product an episode) beside the twin's, with
and without the calibrated table as a prior, in synchronous steps and event-driven; Q-learning and
Delayed Q-learning for a bounded number of episodes on the same footing. Writes its section of
docs/results.md (between its markers; the rest of the file is left as it is).

    PYTHONPATH=. python scripts/cell_learning_study.py [--seeds 10] [--episodes 30] [--jobs 2] [--out docs/results.md]
"""

import argparse
import contextlib
import io
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from scheduler.cli import main as yumi_cell  # noqa: E402
from _sections import write_section  # noqa: E402  (this folder's)
from twin.atomic import validate_output  # noqa: E402

DURATIONS = ROOT / "assets" / "products" / "shaker" / "calibrated.toml"
# Thesis §5.2 (tables 5.4-5.5): Q-learning and Delayed Q-learning needed 313 and 415 episodes to the
# optimum, about 5 hours of the cell's time.
THESIS = "313 / 415 episodes (Q-learning / Delayed Q-learning), about 5 h of cell time"
BOUNDED_SEEDS = 2  # Q-learning and Delayed Q-learning in the cell: their curves, not their convergence


def _train(*argv: str) -> dict:
    out = io.StringIO()
    print(f"cell_learning_study: train {' '.join(argv)}", file=sys.stderr)
    with contextlib.redirect_stdout(out):
        code = yumi_cell(["train", "--durations", str(DURATIONS), "--json", *argv])
    if code != 0:
        raise SystemExit(f"yumi-cell train {' '.join(argv)} exited {code}")
    return json.loads(out.getvalue())


def _median(values: list) -> str:
    finite = [v for v in values if v is not None]
    return "-" if len(finite) < len(values) / 2 else f"{np.median([v if v is not None else np.inf for v in values]):g}"


def _row(name: str, run: dict) -> str:
    episodes = run["episodes_to_optimal"]
    converged = sum(e is not None for e in episodes)
    in_cell = run["env"] == "cell"
    cell_to = [None if t is None else round(t) for t in run.get("cell_time_to_optimal", [])]
    wall_to = [None if t is None else round(t, 1) for t in run.get("wall_time_to_optimal", [])]
    failures = Counter()
    for seed in run.get("failures", []):
        failures.update(seed)
    shown = ", ".join(f"{k} {n}" for k, n in failures.most_common()) or "none"
    return (f"| {name} | {run['dispatch']} | {run['optimal_cycle_time']:.2f} | {len(episodes)} | {run['episodes']} | "
            f"{converged} of {len(episodes)} | {_median(episodes)} | "
            f"{max((e for e in episodes if e is not None), default='-')} | "
            f"{_median(cell_to) if in_cell else '-'} | {_median(wall_to) if in_cell else '-'} | "
            f"{np.median(run['wall_time']):.1f} | "
            f"{shown if in_cell else '-'} |")


def _missed(runs: list[tuple[str, dict]]) -> list[str]:
    """A line per model-based run whose seeds did not all reach the optimum: where each settled."""
    lines = []
    for name, run in runs:
        missed = [(seed, cycle) for seed, episodes, cycle in
                  zip(run["seeds"], run["episodes_to_optimal"], run["final_cycle_time"]) if episodes is None]
        if missed and run["algorithm"] == "model-based":
            lines.append(f"- {name} ({run['dispatch']}): seed " + ", seed ".join(
                f"{seed} ends at {cycle:.2f} s" for seed, cycle in missed) + f" (the optimum {run['optimal_cycle_time']:.2f} s).")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--event-seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    args = parser.parse_args()
    validate_output(str(args.out), [DURATIONS], "--out")
    common = ["--episodes", str(args.episodes), "--jobs", str(args.jobs)]
    seeds, event_seeds = ["--seeds", str(args.seeds)], ["--seeds", str(args.event_seeds)]
    prior = ["--prior", str(DURATIONS)]
    runs = [
        ("model-based, twin", _train("--algorithm", "model-based", *seeds, *common)),
        ("model-based, cell", _train("--algorithm", "model-based", "--env", "cell", *seeds, *common)),
        ("model-based, cell, calibrated prior", _train("--algorithm", "model-based", "--env", "cell", *prior,
                                                        *seeds, *common)),
        ("model-based, twin", _train("--algorithm", "model-based", "--dispatch", "event", *seeds, *common)),
        ("model-based, cell", _train("--algorithm", "model-based", "--dispatch", "event", "--env", "cell",
                                     *event_seeds, *common)),
        ("Q-learning B-C, cell", _train("--algorithm", "q-learning", "--env", "cell", "--seeds", str(BOUNDED_SEEDS),
                                        *common)),
        ("Delayed Q-learning, cell", _train("--algorithm", "delayed-q", "--env", "cell", "--seeds",
                                            str(BOUNDED_SEEDS), *common)),
    ]
    prior_weight = runs[2][1]["prior_weight"]
    section = [
        "", "## Beyond the thesis: learning in the physics cell", "",
        "`yumi-cell train --env cell` learns in the physics cell as the thesis learned on the real one (§5.2): "
        "each step's sub-actions executed there (`cell/env.py`: the arms in physics, the human's durations "
        "drawn from its table), one shaker an episode from warehouse cells ((k - 1) mod 6) + 1, the cell "
        "refilled when all six are used. A failed sub-action scraps the product: the episode ends, the cell "
        "is cleared of it, and the step costs its time plus the optimal cycle time (what building another "
        "takes at best), which the model-based learner also takes as the failed sub-action's duration. "
        "A policy counts as optimal when its expected cycle time at the calibrated means is the optimum's "
        f"(`{DURATIONS.relative_to(ROOT)}`); episodes to the optimum are those after which the greedy policy "
        "stays optimal; cell time and wall time to the optimum are those of those episodes (the learning "
        f"between them included); wall time is one seed's, {args.jobs} seeds at a time on this 2-core machine. "
        f"The prior: the calibrated table as {prior_weight:g} observations of each sub-action. Event-driven "
        "(`--dispatch event`, `twin/event_env.py`): a semi-MDP whose decision is taken at the start and "
        "whenever a sub-action ends, by the exact event-driven search from the state the product is in, on "
        "the estimates (what runs expected to end when its estimate is up), every ended sub-action's duration "
        "learned at once; its optimum is the event-driven one.", "",
        "| run | dispatch | optimum s | seeds | episodes | reached the optimum | median episodes to it | most | "
        "median cell time to it s | median wall time to it s | median wall time per seed s | "
        "failures (sub-agent sub-action: count, all seeds) |",
        "|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---|",
        *(_row(name, run) for name, run in runs), "",
        f"The thesis: {THESIS}. The model-based learner needs tens of products where Q-learning needs "
        "hundreds because every step shows the duration of each of its sub-actions, and a few tens of "
        "(sub-agent, sub-action) durations decide all the state-action values; the prior makes the twin's "
        f"table its first guess, for the cell to confirm. Q-learning and Delayed Q-learning ran {args.episodes} "
        f"episodes on {BOUNDED_SEEDS} seeds in the cell (their curves in `train --rrd`): a bound, not their "
        "convergence, which takes them hundreds of episodes in the twin (§5.2 above).",
        "- A failure is a sub-action the cell could not do from the WIP the learner built, or in that "
        "product's warehouse cells and box slot, which the played schedules do not reach: the product is "
        "scrapped, the failure counted (the last column) and learned as slow.",
        *_missed(runs),
        "- A model-based seed that misses the optimum has learned what the cell's failures warrant, or has "
        "not yet told apart two schedules within tenths of a second: the calibrated table knows no failure "
        "rates, and the learner prices a failure at the rebuild cost, so a sub-action that scrapped a product "
        "in the cell loses to a slower one that did not.", "",
        f"_Generated by `scripts/cell_learning_study.py --seeds {args.seeds} --event-seeds {args.event_seeds} "
        f"--episodes {args.episodes} --jobs {args.jobs}`._"]
    write_section(args.out, "cell_learning_study.py", section, [DURATIONS])
    return 0


if __name__ == "__main__":
    sys.exit(main())
