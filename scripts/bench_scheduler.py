"""Wall time of the scheduler on the full compiled shaker MDP (n = 326 scenario of thesis §5.2.2.3).

Targets: policy iteration under 20 ms; one seed of a learner, run for its default number of
episodes (enough to converge), under 1 s. Prints the median of a few repeats of each, then the
event-driven search (`plan --dispatch event`) on the shaker and on generated chains of panels in 2
and 3 independent branches, with the states it searched.

    PYTHONPATH=. python scripts/bench_scheduler.py [--repeats R]

Measured 2026-12-13 on the 2-core development machine (median of 5; policy iteration of 20):
policy iteration 1.05 ms; Q-learning B-C averaged reward, high variance, 1000 episodes 0.343 s;
Delayed Q-learning m=1 ε1=1, low variance, 2000 episodes 0.535 s; m=5, high variance, 2000
episodes 0.678 s.
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scheduler.experiments import DEFAULT_EPISODES, TrainingConfig, train_seed  # noqa: E402
from scheduler.policy_iteration import reference_optimum  # noqa: E402
from scripts.bench_compile import branches_of_chains  # noqa: E402
from twin.drawing import drawio_file  # noqa: E402
from twin.durations import Duration, DurationTable, read_durations, reward_model  # noqa: E402
from twin.events import EventTwin  # noqa: E402
from twin.mdp import compile_workflow  # noqa: E402

SHAKER = ROOT / "assets/products/shaker/workflow.drawio"
DURATIONS = ROOT / "assets/products/shaker/reference.toml"
LEARNERS = {  # the thesis' best settings (§5.2.2), each at the variance it is recommended for
    "Q-learning B-C, averaged reward, high variance": (
        TrainingConfig("q-learning", DEFAULT_EPISODES["q-learning"], "B-C", averaged_reward=True), 1.0),
    "Delayed Q-learning m=1 eps1=1, low variance": (
        TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"], m=1, eps1=1.0), 0.25),
    "Delayed Q-learning m=5 eps1=1, high variance": (
        TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"], m=5, eps1=1.0), 1.0),
}


def _median_seconds(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    mdp = compile_workflow(SHAKER)
    table = read_durations(DURATIONS)
    rewards = reward_model(mdp, table)
    seconds = _median_seconds(lambda: reference_optimum(mdp, rewards), max(args.repeats, 20))
    print(f"policy iteration (full shaker MDP)                      {seconds * 1e3:8.2f} ms  "
          f"target < 20 ms")
    for name, (config, human_var) in LEARNERS.items():
        model = reward_model(mdp, table, human_var)
        optimum = reference_optimum(mdp, model).cycle_time
        outcome = []
        seconds = _median_seconds(
            lambda: outcome.append(train_seed(mdp, model, config, 0, optimum)), args.repeats)
        converged = outcome[-1].episodes_to_optimal
        print(f"{name:<50} {seconds:8.3f} s   target < 1 s  ({config.episodes} episodes, "
              f"seed 0 optimal from episode {converged if converged else 'never'})", flush=True)
    _bench_event_search(mdp, rewards, "the shaker, table 5.1")
    with tempfile.TemporaryDirectory(prefix="yumi-cell-bench-") as folder:
        for branches, panels in ((2, 6), (3, 4), (3, 6)):
            path = Path(folder) / f"chains_{branches}x{panels}.drawio"
            path.write_text(drawio_file(branches_of_chains(branches, panels).spec()), encoding="utf-8")
            chains = compile_workflow(path)
            # Durations 1-9 s spread over the (sub-action, sub-agent) pairs, the same every run.
            pairs = sorted({(chains.sub_actions[i], agent) for row in chains.action_table
                            for i, agent in zip(row, chains.sub_agents) if i})
            table = DurationTable(str(path), {pair: Duration(float(1 + (7 * n) % 9), 0.0)
                                              for n, pair in enumerate(pairs)})
            _bench_event_search(chains, reward_model(chains, table), f"{branches} branches x {panels} panels")
    return 0


def _bench_event_search(mdp, rewards, name: str) -> None:
    started = time.perf_counter()
    schedule = EventTwin(mdp, rewards).optimal_schedule()
    seconds = time.perf_counter() - started
    synchronous = reference_optimum(mdp, rewards).cycle_time
    print(f"event-driven search, {name:<28} {seconds:8.3f} s   {schedule.states_searched:,} states; "
          f"cycle {schedule.cycle_time:.2f} s against {synchronous:.2f} s synchronous ({mdp.n_states} WIPs)",
          flush=True)


if __name__ == "__main__":
    sys.exit(main())
