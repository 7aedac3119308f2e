"""Benchmark: compile time (parse + graph + MDP) of the shaker, of generated workflows, and of the
big drawings of issue 7 (a long chain, loose circles, many independent branches).

Targets of issue 2: the shaker under 20 ms, three independent branches of eight panels under 2 s.
Issue 7: a 25 000-panel chain and 20 000 loose circles in a few seconds; 11 independent branches
(2 049 WIPs, many concurrent sub-actions) in a few seconds; 14 independent branches refused (over
the state limit) at once, naming the size.
    python scripts/bench_compile.py [--repeats N]
"""

import argparse
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

from twin.drawing import LayeredShape, drawio_file
from twin.errors import WorkflowError
from twin.mdp import compile_workflow

ROOT = Path(__file__).resolve().parent.parent
AGENTS = ("RobR", "RobL", "Op")


def branches_of_chains(branches: int, panels: int) -> LayeredShape:
    """Independent branches of `panels` panels each, joined by one panel (one branch: a chain
    ending in one tail panel); every panel: a robot arm or the operator."""
    n_panels = branches * panels + 1
    selections = tuple(frozenset({AGENTS[i % 2], "Op"}) for i in range(n_panels))
    return LayeredShape(sub_agents=AGENTS, layers=((1,) * panels,) * branches,
                        tail=0 if branches > 1 else 1, selections=selections)


def time_compile(path: Path, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            result = compile_workflow(path)
        except WorkflowError as error:  # the refusal is the result under test
            result = error
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="repeats of the small cases")
    args = parser.parse_args()
    cases = [  # name, drawing (None: the shaker), drawing options, repeats, target seconds
        ("shaker", None, {}, args.repeats, 0.020),
        ("3 branches x 8 panels", branches_of_chains(3, 8), {}, args.repeats, 2.0),
        ("chain of 25 000 panels", branches_of_chains(1, 25_000), {}, 1, 5.0),
        ("20 001 loose circles", branches_of_chains(1, 6_666), {"circles_as_children": False}, 1, 5.0),
        ("11 branches x 1 panel", branches_of_chains(11, 1), {}, 1, 5.0),
        ("14 branches x 2 (refused)", branches_of_chains(14, 2), {}, 3, 1.0),
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, shape, options, repeats, target in cases:
            path = ROOT / "assets/products/shaker/workflow.drawio"
            if shape is not None:
                path = Path(tmp) / "generated.drawio"
                path.write_text(drawio_file(shape.spec(), **options))
            print(f"compiling {name} ({path.stat().st_size / 1e3:,.0f} kB) ...", file=sys.stderr)
            seconds, result = time_compile(path, repeats)
            counts = ("refused", "", "") if isinstance(result, WorkflowError) else \
                (result.n_states, result.n_actions, result.n_state_action_pairs)
            rows.append((name, *counts, seconds, target))
            if isinstance(result, WorkflowError):
                print(f"  {result}", file=sys.stderr)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'workflow':26} {'states':>7} {'actions':>8} {'pairs':>8} {'median ms':>10} {'target ms':>10}")
    for name, states, actions, pairs, seconds, target in rows:
        print(f"{name:26} {states:>7} {actions:>8} {pairs:>8} {seconds * 1e3:10.2f} {target * 1e3:10.0f}")
    print(f"peak resident memory of the whole run: {peak_mb:,.0f} MB")


if __name__ == "__main__":
    main()
