"""Reproduce thesis chapter 5 on the compiled shaker MDP: tables 5.2–5.8 (median over seeds of the
minimum number of episodes to the optimal policy), the learning-phase working times of §5.2.2.3
(eq. 5.10–5.11) and the throughput and OEE of §5.2.3; write them beside the thesis' numbers to
docs/results.md.

    PYTHONPATH=. python scripts/reproduce_thesis.py [--seeds 10] [--jobs 2] [--out docs/results.md]
"""

import argparse
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from scheduler.experiments import (DEFAULT_EPISODES, SeedResult, TrainingConfig,  # noqa: E402
                                   median_episodes, train_seeds)
from scheduler.metrics import WaitSplit, schedule_indexes  # noqa: E402
from scheduler.policy_iteration import reference_optimum  # noqa: E402
from scheduler.scenarios import THESIS_SCENARIOS, build_scenario  # noqa: E402
from scheduler.schedule import format_schedule  # noqa: E402
from scheduler.strategies import ALPHA_TRENDS, EPSILON_TRENDS, EXPONENTIAL_RATE  # noqa: E402
from twin.atomic import write_text_atomic  # noqa: E402
from twin.durations import read_durations, reward_model  # noqa: E402
from twin.mdp import compile_workflow  # noqa: E402

SHAKER = ROOT / "assets/workflows/shaker.drawio"
DURATIONS = ROOT / "assets/durations/thesis.toml"
VARIANCES = {"zero": 0.0, "low": 0.25, "high": 1.0}  # human variance, thesis §5.2

# The thesis' numbers (chapter 5), "/" where it reports a sub-optimal convergence.
THESIS_5_2 = {("A", "C"): 447, ("B", "C"): 514, ("A", "D1"): 597, ("B", "D1"): 594,
              ("A", "D2"): 604, ("B", "D2"): 597, ("A", "D3"): 607, ("B", "D3"): 599}
THESIS_5_3 = {("A", "C"): 554, ("B", "C"): 398, ("A", "D1"): 840, ("B", "D1"): 589,
              ("A", "D2"): 845, ("B", "D2"): 592, ("A", "D3"): 847, ("B", "D3"): 596}
THESIS_5_4 = {  # eps1 -> (zero, low, high)
    0.5: (314, 324, 1512), 1.0: (311, 313, 1508), 1.5: (310, "/", "/"), 2.0: (309, "/", "/"),
    2.5: ("/", "/", "/"), 3.0: ("/", "/", "/")}
THESIS_5_5 = {1: (313, "/"), 2: (610, "/"), 3: (912, "/"), 4: (1218, "/"), 5: (1506, 1508)}
# Tables 5.6 and 5.7 lost one Q-learning cell in the source text: one number survives per table.
THESIS_SCENARIO = {6: {"Q-learning": "29 (one cell lost)", "Delayed Q-learning": (7, 40)},
                   55: {"Q-learning": "133 (one cell lost)", "Delayed Q-learning": (54, 257)},
                   326: {"Q-learning": (398, 415), "Delayed Q-learning": (313, 1508)}}
THESIS_LEARNING_PHASE = {"low": (18798, 21532), "high": (89231, 22475)}  # (Delayed Q, Q), seconds


class Study:
    """Runs cells of seeded learners on one scenario and keeps their results."""

    def __init__(self, seeds: int, jobs: int) -> None:
        self.mdp = compile_workflow(SHAKER)
        self.table = read_durations(DURATIONS)
        self.seeds = list(range(seeds))
        self.jobs = jobs

    def run(self, config: TrainingConfig, variance: str, scenario: int = 326) -> list[SeedResult]:
        rewards = reward_model(self.mdp, self.table, VARIANCES[variance])
        restricted = build_scenario(self.mdp, reference_optimum(self.mdp, rewards), scenario).mdp
        optimum = reference_optimum(restricted, rewards).cycle_time
        label = (f"{config.algorithm} {config.strategy if config.algorithm == 'q-learning' else ''}"
                 f"{' avg' if config.averaged_reward else ''} m={config.m} eps1={config.eps1} "
                 f"var={variance} n={scenario}")
        return train_seeds(restricted, rewards, config, self.seeds, optimum, self.jobs, label)


def _cell(results: list[SeedResult]) -> str:
    median = median_episodes(results)
    converged = sum(r.episodes_to_optimal is not None for r in results)
    shown = "/" if median is None else f"{median:g}"
    return f"{shown} ({converged}/{len(results)})"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *["| " + " | ".join(row) + " |" for row in rows], ""]


def q_learning_tables(study: Study, averaged: bool) -> list[str]:
    thesis = THESIS_5_3 if averaged else THESIS_5_2
    rows = []
    for epsilon in EPSILON_TRENDS:
        row = [epsilon]
        for alpha in ALPHA_TRENDS:
            config = TrainingConfig("q-learning", DEFAULT_EPISODES["q-learning"],
                                    f"{alpha}-{epsilon}", averaged_reward=averaged)
            row += [_cell(study.run(config, "low")), str(thesis[(alpha, epsilon)])]
        rows.append(row)
    return _table(["ε \\ α", "A ours", "A thesis", "B ours", "B thesis"], rows)


def delayed_q_eps1_table(study: Study) -> list[str]:
    rows = []
    for eps1, thesis in THESIS_5_4.items():
        row = [f"{eps1:g}"]
        for variance, thesis_value in zip(("zero", "low", "high"), thesis):
            m = 5 if variance == "high" else 1  # §5.2.1.2
            config = TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"], m=m, eps1=eps1)
            row += [_cell(study.run(config, variance)), str(thesis_value)]
        rows.append(row)
    return _table(["ε1", "zero ours", "zero thesis", "low ours", "low thesis", "high ours",
                   "high thesis"], rows)


def delayed_q_m_table(study: Study) -> list[str]:
    rows = []
    for m, thesis in THESIS_5_5.items():
        row = [str(m)]
        for variance, thesis_value in zip(("low", "high"), thesis):
            config = TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"], m=m, eps1=1.0)
            row += [_cell(study.run(config, variance)), str(thesis_value)]
        rows.append(row)
    return _table(["m", "low ours", "low thesis", "high ours", "high thesis"], rows)


def scenario_tables(study: Study) -> tuple[list[str], dict[str, list[SeedResult]]]:
    lines: list[str] = []
    full_mdp_runs: dict[str, list[SeedResult]] = {}
    q_config = TrainingConfig("q-learning", DEFAULT_EPISODES["q-learning"], "B-C", averaged_reward=True)
    dq_config = TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"], eps1=1.0)
    for number, scenario in zip(("5.6", "5.7", "5.8"), THESIS_SCENARIOS):
        rewards = reward_model(study.mdp, study.table)
        built = build_scenario(study.mdp, reference_optimum(study.mdp, rewards), scenario)
        lines += [f"### Table {number}: scenario n = {scenario} (ours: {built.free_pairs} free "
                  f"state-action pairs, {built.mdp.n_state_action_pairs} admissible pairs left)", ""]
        rows = []
        for name, config in (("Q-learning", q_config), ("Delayed Q-learning", dq_config)):
            thesis = THESIS_SCENARIO[scenario][name]
            row = [name]
            for k, variance in enumerate(("low", "high")):
                run_config = replace(config, m=5) if name == "Delayed Q-learning" and variance == "high" \
                    else config
                results = study.run(run_config, variance, scenario)
                if scenario == 326:
                    full_mdp_runs[f"{name} {variance}"] = results
                row += [_cell(results), str(thesis[k]) if isinstance(thesis, tuple) else thesis]
            rows.append(row)
        lines += _table(["algorithm", "low ours", "low thesis", "high ours", "high thesis"], rows)
    return lines, full_mdp_runs


def learning_phase_lines(runs: dict[str, list[SeedResult]]) -> list[str]:
    def mean_phase(results: list[SeedResult]) -> float | None:
        phases = [r.learning_phase_time for r in results if r.learning_phase_time is not None]
        return float(np.mean(phases)) if phases else None

    rows = []
    for variance in ("low", "high"):
        dq, q = mean_phase(runs[f"Delayed Q-learning {variance}"]), mean_phase(runs[f"Q-learning {variance}"])
        thesis_dq, thesis_q = THESIS_LEARNING_PHASE[variance]
        ratio = f"{dq / q:.2f}" if dq and q else "-"
        rows.append([variance, f"{dq:.0f}" if dq else "-", str(thesis_dq), f"{q:.0f}" if q else "-",
                     str(thesis_q), ratio, f"{thesis_dq / thesis_q:.2f}"])
    return _table(["variance", "Delayed Q ours [s]", "Delayed Q thesis [s]", "Q ours [s]",
                   "Q thesis [s]", "ratio ours", "ratio thesis"], rows)


def optimal_schedule_lines(study: Study) -> list[str]:
    rewards = reward_model(study.mdp, study.table)
    optimum = reference_optimum(study.mdp, rewards)
    indexes = schedule_indexes(WaitSplit.of(study.mdp), rewards.mean[optimum.path])
    rows = [
        ["cycle time [s]", f"{indexes.cycle_time:.2f}", "43.25"],
        ["throughput [pz/h]", f"{indexes.throughput_per_hour:.2f}", "83.23"],
        ["human wait [s]", f"{indexes.human_wait:.3f}", "9.2"],
        ["robot wait [s]", f"{indexes.robot_wait:.3f}", "9.2"],
        ["efficiency (human's wait)", f"{indexes.human_efficiency:.3f}", "0.79"],
        ["efficiency (robot's wait)", f"{indexes.robot_efficiency:.3f}", "0.79"],
        ["OEE (human's wait)", f"{indexes.human_oee:.3f}", "0.74"],
        ["OEE (robot's wait)", f"{indexes.robot_oee:.3f}", "0.74"],
    ]
    return ["```", format_schedule(study.mdp, optimum.path, rewards), "```", "",
            *_table(["index", "ours", "thesis"], rows)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "docs/results.md"))
    args = parser.parse_args()
    study = Study(args.seeds, args.jobs)
    scenarios, full_mdp_runs = scenario_tables(study)
    lines = [
        NOTES["intro"], "",
        "## Table 5.2: Q-learning, normal reward, low human variance", "",
        *q_learning_tables(study, averaged=False), NOTES["5.2"], "",
        "## Table 5.3: Q-learning, averaged reward, low human variance", "",
        *q_learning_tables(study, averaged=True), NOTES["5.3"], "",
        "## Table 5.4: Delayed Q-learning, ε1 (m = 1 at zero and low, m = 5 at high variance)", "",
        *delayed_q_eps1_table(study), NOTES["5.4"], "",
        "## Table 5.5: Delayed Q-learning, m (ε1 = 1)", "",
        *delayed_q_m_table(study), NOTES["5.5"], "",
        "## Tables 5.6–5.8: the scenarios of §5.2.2 (Q-learning B-C with averaged reward; "
        "Delayed Q-learning ε1 = 1, m = 1 at low and m = 5 at high variance)", "",
        *scenarios, NOTES["scenarios"], "",
        "## §5.2.2.3: learning-phase working time on the full MDP (eq. 5.10–5.11)", "",
        *learning_phase_lines(full_mdp_runs), NOTES["phase"], "",
        "## §5.2.3: the optimal schedule (table 5.9), throughput and OEE", "",
        *optimal_schedule_lines(study), NOTES["optimum"], "",
        f"_Generated by `scripts/reproduce_thesis.py --seeds {args.seeds}`; ε decay rate "
        f"k = {EXPONENTIAL_RATE:g}; episodes per run: Q-learning {DEFAULT_EPISODES['q-learning']}, "
        f"Delayed Q-learning {DEFAULT_EPISODES['delayed-q']}._",
    ]
    write_text_atomic(args.out, "\n".join(lines) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


NOTES = {key: "" for key in ("intro", "5.2", "5.3", "5.4", "5.5", "scenarios", "phase", "optimum")}

if __name__ == "__main__":
    sys.exit(main())
