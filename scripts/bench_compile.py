"""Benchmark: compile time (parse + graph + MDP) of the shaker and of a generated 3 x 8 workflow.

Targets of issue 2: the shaker under 20 ms, three independent branches of eight panels under 2 s.
    python scripts/bench_compile.py [--repeats N]
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from twin.drawing import LayeredShape, drawio_file
from twin.mdp import compile_workflow

ROOT = Path(__file__).resolve().parent.parent


def three_by_eight() -> LayeredShape:
    """Three independent branches of eight panels each (every panel: a robot arm or the operator)."""
    layers = ((1,) * 8,) * 3
    agents = ("RobR", "RobL", "Op")
    n_panels = 3 * 8 + 1
    selections = tuple(frozenset({agents[i % 2], "Op"}) for i in range(n_panels))
    return LayeredShape(sub_agents=agents, layers=layers, tail=0, selections=selections)


def time_compile(path: Path, repeats: int) -> tuple[float, object]:
    times, mdp = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        mdp = compile_workflow(path)
        times.append(time.perf_counter() - start)
    return statistics.median(times), mdp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        generated = Path(tmp) / "three_by_eight.drawio"
        generated.write_text(drawio_file(three_by_eight().spec()))
        rows = []
        for name, path, target in (("shaker", ROOT / "assets/workflows/shaker.drawio", 0.020),
                                   ("3 branches x 8 panels", generated, 2.0)):
            print(f"compiling {name} ...", file=sys.stderr)
            seconds, mdp = time_compile(path, args.repeats)
            rows.append((name, mdp.n_states, mdp.n_actions, mdp.n_state_action_pairs, seconds, target))
    print(f"{'workflow':24} {'states':>7} {'actions':>8} {'pairs':>8} {'median ms':>10} {'target ms':>10}")
    for name, states, actions, pairs, seconds, target in rows:
        print(f"{name:24} {states:7d} {actions:8d} {pairs:8d} {seconds * 1e3:10.2f} {target * 1e3:10.0f}")


if __name__ == "__main__":
    main()
