"""Wall time of the scheduler on the full compiled shaker MDP (n = 326 scenario of thesis §5.2.2.3).

Targets: policy iteration under 20 ms; one seed of a learner, run for its default number of
episodes (enough to converge), under 1 s. Prints the median of a few repeats of each.

    PYTHONPATH=. python scripts/bench_scheduler.py [--repeats R]

Measured 2026-12-13 on the 2-core development machine (median of 5; policy iteration of 20):
policy iteration 1.05 ms; Q-learning B-C averaged reward, high variance, 1000 episodes 0.343 s;
Delayed Q-learning m=1 ε1=1, low variance, 2000 episodes 0.535 s; m=5, high variance, 2000
episodes 0.678 s.
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scheduler.experiments import DEFAULT_EPISODES, TrainingConfig, train_seed  # noqa: E402
from scheduler.policy_iteration import reference_optimum  # noqa: E402
from twin.durations import read_durations, reward_model  # noqa: E402
from twin.mdp import compile_workflow  # noqa: E402

SHAKER = ROOT / "assets/workflows/shaker.drawio"
DURATIONS = ROOT / "assets/durations/thesis.toml"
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
