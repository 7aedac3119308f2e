"""Reproduce thesis chapter 5 on the compiled shaker MDP: tables 5.2–5.8 (median over seeds of the
minimum number of episodes to the optimal policy), the learning-phase working times of §5.2.2.3
(eq. 5.10–5.11) and the throughput and OEE of §5.2.3, with the model-based learner and the
event-driven schedules beside them; write them beside the thesis' numbers to docs/results.md
(§7, the dynamic assignment, is scripts/adapt_study.py's section, kept as the other studies' are).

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
from scheduler.metrics import WaitSplit, regret, schedule_indexes  # noqa: E402
from scheduler.policy_iteration import reference_optimum  # noqa: E402
from scheduler.scenarios import THESIS_SCENARIOS, build_scenario  # noqa: E402
from scheduler.schedule import format_event_schedule, format_schedule  # noqa: E402
from scheduler.strategies import ALPHA_TRENDS, EPSILON_TRENDS, EXPONENTIAL_RATE  # noqa: E402
from twin.atomic import validate_output, write_text_atomic  # noqa: E402
from twin.durations import read_durations, reward_model, truncated_normal  # noqa: E402
from twin.events import EventTwin  # noqa: E402
from twin.mdp import compile_workflow  # noqa: E402
from _sections import study_sections  # noqa: E402  (this folder's)

SHAKER = ROOT / "assets/products/shaker/workflow.drawio"
DURATIONS = ROOT / "assets/products/shaker/reference.toml"
CALIBRATED = ROOT / "assets/products/shaker/calibrated.toml"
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
THESIS_LEARNING_EPISODES = {"low": (313, 398), "high": (1508, 415)}  # eq. 5.11 and §5.2.2.3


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
    """Mean learning-phase working time over the converged seeds, and the ratios of eq. 5.10–5.11
    (the episode ratio from the medians over the converged seeds)."""
    def converged(results: list[SeedResult]) -> list[SeedResult]:
        return [r for r in results if r.episodes_to_optimal is not None]

    def ratio(dq: list[float], q: list[float], average) -> str:
        return f"{average(dq) / average(q):.2f}" if dq and q else "-"

    rows = []
    for variance in ("low", "high"):
        dq = converged(runs[f"Delayed Q-learning {variance}"])
        q = converged(runs[f"Q-learning {variance}"])
        dq_time, q_time = [r.learning_phase_time for r in dq], [r.learning_phase_time for r in q]
        thesis_dq, thesis_q = THESIS_LEARNING_PHASE[variance]
        thesis_dq_episodes, thesis_q_episodes = THESIS_LEARNING_EPISODES[variance]
        rows.append([variance, f"{np.mean(dq_time):.0f}" if dq else "-", str(thesis_dq),
                     f"{np.mean(q_time):.0f}" if q else "-", str(thesis_q),
                     ratio(dq_time, q_time, np.mean), f"{thesis_dq / thesis_q:.2f}",
                     ratio([r.episodes_to_optimal for r in dq], [r.episodes_to_optimal for r in q],
                           np.median),
                     f"{thesis_dq_episodes / thesis_q_episodes:.2f}"])
    return _table(["variance", "Delayed Q ours [s]", "Delayed Q thesis [s]", "Q ours [s]",
                   "Q thesis [s]", "time ratio ours", "time ratio thesis", "episode ratio ours",
                   "episode ratio thesis"], rows)


REGRET_EPISODES = 200  # regret compared over the first episodes, which every learner's runs hold


def model_based_lines(study: Study, full_mdp_runs: dict[str, list[SeedResult]]) -> list[str]:
    """The model-based learner beside the thesis' two on the full MDP: episodes to the optimal policy,
    learning-phase working time, and the regret of eq. 5.9 after REGRET_EPISODES episodes."""
    config = TrainingConfig("model-based", DEFAULT_EPISODES["model-based"])
    rows = []
    for variance in ("low", "high"):
        optimum = reference_optimum(study.mdp, reward_model(study.mdp, study.table, VARIANCES[variance])).cycle_time
        learners = {"Q-learning": full_mdp_runs[f"Q-learning {variance}"],
                    "Delayed Q-learning": full_mdp_runs[f"Delayed Q-learning {variance}"],
                    "model-based": study.run(config, variance)}
        for name, results in learners.items():
            phases = [r.learning_phase_time for r in results if r.learning_phase_time is not None]
            regrets = [regret(r.trace.greedy_cycle_times[:REGRET_EPISODES], optimum)[-1] for r in results]
            rows.append([variance, name, _cell(results), f"{np.mean(phases):.0f}" if phases else "-",
                         f"{np.mean(regrets):.0f}"])
    return _table(["variance", "learner", "episodes to optimal", "learning-phase working time [s]",
                   f"regret after {REGRET_EPISODES} episodes [s]"], rows)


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
    sampled = _sampled_indexes(study, optimum.path)
    sampled_rows = [[variance, *(f"{value:.3f}" for value in values)]
                    for variance, values in sampled.items()]
    return ["```", format_schedule(study.mdp, optimum.path, rewards), "```", "",
            *_table(["index", "ours (mean durations)", "thesis"], rows),
            f"Mean over {SAMPLED_PRODUCTS} sampled executions of the optimal schedule (seed 0):", "",
            *_table(["human variance", "cycle time [s]", "human wait [s]", "robot wait [s]"],
                    sampled_rows)]


SAMPLED_PRODUCTS = 20000


def _sampled_indexes(study: Study, path: list[int]) -> dict[str, tuple[float, float, float]]:
    """Mean cycle time and wait times of the schedule executed with sampled durations."""
    split = WaitSplit.of(study.mdp)
    means = {}
    for variance in ("low", "high"):
        rewards = reward_model(study.mdp, study.table, VARIANCES[variance])
        rng = np.random.default_rng(0)
        draws = np.array([[rewards.sample_durations(a, rng) for a in path]
                          for _ in range(SAMPLED_PRODUCTS)])  # [products, steps, sub-agents]
        human, robot = split.wait_times(draws.reshape(-1, draws.shape[-1]))
        means[variance] = (float(draws.max(axis=2).sum(axis=1).mean()),
                           float(human.sum() / SAMPLED_PRODUCTS), float(robot.sum() / SAMPLED_PRODUCTS))
    return means


def event_driven_lines(study: Study) -> list[str]:
    """The event-driven optimum beside the synchronous one at table 5.1's means and the calibrated
    ones, its schedule, and both schedules executed with sampled durations."""
    rows = []
    for name, path in (("table 5.1 (reference.toml)", DURATIONS), ("calibrated in the cell (calibrated.toml)", CALIBRATED)):
        rewards = reward_model(study.mdp, read_durations(path))
        synchronous = reference_optimum(study.mdp, rewards).cycle_time
        schedule = EventTwin(study.mdp, rewards).optimal_schedule()
        rows.append([name, f"{synchronous:.2f}", f"{schedule.cycle_time:.2f}",
                     f"{100 * (schedule.cycle_time / synchronous - 1):+.1f} %", f"{schedule.states_searched}"])
    rewards = reward_model(study.mdp, study.table)
    schedule = EventTwin(study.mdp, rewards).optimal_schedule()
    waits = schedule.wait_times(study.mdp.sub_agents)
    sampled = _sampled_indexes(study, reference_optimum(study.mdp, rewards).path)
    sampled_rows = []
    for variance in ("low", "high"):
        spread = reward_model(study.mdp, study.table, VARIANCES[variance]).per_sub_action(study.mdp)
        rng = np.random.default_rng(0)
        cycles = []
        for _ in range(SAMPLED_PRODUCTS):
            durations = [max(truncated_normal(np.array([spread[(e.sub_action, a)][0]]),
                                              np.array([spread[(e.sub_action, a)][1]]), rng)[0] for a in e.agents)
                         for e in schedule.entries]
            cycles.append(schedule.dispatched_cycle_time(durations))
        sampled_rows.append([variance, f"{sampled[variance][0]:.3f}", f"{np.mean(cycles):.3f}"])
    return [*_table(["durations", "synchronous optimum [s]", "event-driven optimum [s]", "gain", "states searched"],
                    rows),
            "The event-driven optimum at table 5.1's means (`yumi-cell plan ... --dispatch event`):", "",
            "```", format_event_schedule(study.mdp.sub_agents, schedule), "```", "",
            "Wait at the means: " + ", ".join(f"{agent} {seconds:.2f} s" for agent, seconds in waits.items())
            + ".", "",
            f"Mean over {SAMPLED_PRODUCTS} sampled executions (seed 0) of each optimal schedule, every sub-action "
            "started once what it waits for has ended:", "",
            *_table(["human variance", "synchronous (table 5.9) [s]", "event-driven [s]"], sampled_rows)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "docs/results.md"))
    args = parser.parse_args()
    validate_output(args.out, [SHAKER, DURATIONS], "--out")  # before minutes of runs, not after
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
        "## Beyond the thesis: a model-based learner on the full MDP (beside tables 5.6–5.8)", "",
        NOTES["model-based-intro"], "", *model_based_lines(study, full_mdp_runs), "", NOTES["model-based"], "",
        "## §5.2.3: the optimal schedule (table 5.9), throughput and OEE", "",
        *optimal_schedule_lines(study), NOTES["optimum"], "",
        "## Beyond the thesis: event-driven schedules (no synchronous steps, §4.4)", "",
        NOTES["event-intro"], "", *event_driven_lines(study), NOTES["event"], "",
        f"_Generated by `scripts/reproduce_thesis.py --seeds {args.seeds}`; ε decay rate "
        f"k = {EXPONENTIAL_RATE:g}; episodes per run: Q-learning {DEFAULT_EPISODES['q-learning']}, "
        f"Delayed Q-learning {DEFAULT_EPISODES['delayed-q']}._",
    ]
    # The sections other studies write into the same file (scripts/_sections.py) are kept.
    kept = Path(args.out).read_text(encoding="utf-8") if Path(args.out).is_file() else ""
    for section in study_sections(kept):
        lines += ["", section]
    write_text_atomic(args.out, "\n".join(lines) + "\n", [SHAKER, DURATIONS])
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


# Why our numbers differ from the thesis', one line per difference. They name causes, not values:
# every number in docs/results.md comes from the runs above.
NOTES = {
    "intro": """# Thesis chapter 5 reproduced on the compiled shaker MDP

Every number up to the event-driven schedules comes from `scripts/reproduce_thesis.py` (the sections
after it, from the study script each names): learners that interact with the twin's
environment (`twin.env.AssemblyEnv`) on the MDP that `twin.mdp.compile_workflow` builds from
`assets/products/shaker/workflow.drawio` (58 states, 82 actions, 329 admissible state-action pairs; the
thesis' 330 counts the absorbing state's cost-free self-loop), with the durations of
`assets/products/shaker/reference.toml` (table 5.1; YuMi variance 0.01 s², human variance 0 / 0.25 / 1.0 s²
for "zero" / "low" / "high"). The reference optimum is policy iteration (algorithm 13, γ = 0.99).

How to read a cell: `median (converged seeds / seeds)`. The median is the minimum number of episodes
to the optimal policy over seeds 0–9 — the episode from which the greedy path's expected cycle time
equals the policy-iteration optimum (within 1e-9 s) in every later episode — with a seed that never
converged counted as infinitely many; `/` means that median is infinite (half the seeds or more
never converged). The thesis' `/` means "sub-optimal convergence".

Differences that run through every table:
- The thesis sets the Q-learning learning phase, over which α and ε fall to 0, to the number of
  episodes each strategy needed (circular: §5.2.1.1); we fix it at 1000 episodes for every cell.
  Q-learning converges late in its phase, when ε is small, so our Q-learning counts scale with it.
- Figure 5.1 (the shape of the ε strategies) is not in the text: our exponential is e^(−kx)
  rescaled to reach exactly 0 at the last episode, k = 5 (`scheduler/strategies.py`).
- Delayed Q-learning is the algorithm 2 as printed; the absorbing state has value 0 (the SSP's).
""",
    "5.2": """- Ours are later than the thesis' in every cell: the fixed 1000-episode learning phase (above)
  against the thesis' per-strategy phases of 447–607 episodes.
- Strategy B with the normal reward does not converge in every seed: α held at 0.95 for 85% of the
  phase makes Q follow single noisy rewards; the thesis reports convergence for all eight.
- As in the thesis, A-C is the best strategy with the normal reward.
""",
    "5.3": """- As in the thesis, B-C is the best strategy with the averaged reward, and its median is close.
- Our A and D columns converge earlier than the thesis': the difference in learning-phase length
  and ε shape (above) matters most for the strategies that hold ε or decay α early.
- The averaged reward converges in every seed for all eight strategies, the normal reward does not:
  the thesis' argument that reward averaging "behaves well in the face of stochasticity".
""",
    "5.4": """- Zero variance: every ε1 up to 2 converges at one episode per admissible pair (329), a little
  later than the thesis' 309–314; like the thesis, large ε1 stops converging (2.5: in some
  seeds, 3: in all).
- Low and high variance: only about half the seeds reach the optimum where the thesis reports a
  median. A pair's Q stops changing once an attempted update would lower it by less than
  2·ε1 = 2 s, and with m = 1 each update rests on one noisy sample, so the learned Q-values carry
  sample-dependent errors of up to about 2 s per pair, while the optimum leads its runner-up
  schedule (43.98 s) by 0.41 s; the failing seeds end on that schedule or on others a few seconds
  longer. With no noise the errors are the same in every run and happen to keep the order.
- We found no faithful reading of algorithm 2 that avoids this. (A side experiment, not in this
  script: valuing the absorbing state's self-loop at 1/(1−γ), row 3 on the thesis' 330 pairs,
  moved the converging seeds to episodes 315–320, nearer the thesis' 313, and still failed in half
  the seeds.)
""",
    "5.5": """- Our counts are m times the admissible pairs (329, 658, 987, 1316, 1645), the thesis' about m
  times 305: each pair needs m visits before its first update.
- Larger m averages the noise and converges in more seeds at low variance (m = 3: every seed), but
  not in every seed at m = 4 and 5; at high variance m = 4 already converges in most seeds, the
  thesis in none.
""",
    "scenarios": """- n: our n counts the admissible pairs of reachable states with at least two actions
  (`scheduler/scenarios.py`); the 6 and 55 restrictions hit it exactly, the full MDP has 327 where
  the thesis counts 326. Our restrictions free the states nearest the initial state along the
  optimal path, the thesis' (figures 5.12, 5.15) are pictures we do not have, so the free pairs
  differ and so do the numbers.
- Tables 5.6 and 5.7 lost one Q-learning cell in the source text; we show the surviving number in
  both columns.
- Q-learning lands near the thesis in every scenario and converges in every seed.
- Delayed Q-learning is slower than the thesis' and misses the optimum in some seeds for the reason
  given under table 5.4 (one noisy sample fixes a Q-value at m = 1). At n = 6 our six free pairs
  are the six actions of the initial state, each leading into its own pinned chain whose optimistic
  Q-values fall one update per visit, so it needs well over 6 episodes even at zero human variance
  (`yumi-cell train ... --algorithm delayed-q --scenario 6 --human-var 0`).
""",
    "phase": """- Working times are means over the converged seeds only: a seed that never converged has no
  learning phase to sum.
- Delayed Q-learning's working time is near the thesis'; Q-learning's is longer, as it converges
  later (table 5.8).
- The thesis' point is that in working time Delayed Q-learning fares worse than in episodes (time
  ratio above episode ratio), because its sub-optimal schedules are "really high" until the jump.
  Compare the two ratio columns: where ours is the other way round, our Q-learning's exploratory
  episodes last longer on average than Delayed Q-learning's, the reverse of the thesis' finding;
  how long Q-learning explores is set by the ε shape of figure 5.1, which the text does not give.
""",
    "optimum": """- The schedule is table 5.9 exactly.
- Cycle time: the table 5.1 means along table 5.9 sum to 43.57 s
  (5.5342 + 7.145 + 4.525 + 8.1175 + 8.875 + 5.1233 + 4.25); the thesis prints 43.25 s, which no
  reading of table 5.1 gives. Sampling does not explain it either: the mean sampled cycle time is
  higher (last table), since the mean of a maximum exceeds the maximum of the means.
  Throughput and efficiencies follow from the cycle time.
- Wait times: the first table is at the mean durations, where the two sides differ. The thesis'
  9.2 s for both is close to the mean of the sampled wait times at low variance (last table).
""",
    "model-based-intro": """`yumi-cell train ... --algorithm model-based` (`scheduler/model_based.py`): an action's duration
is the longest of its sub-actions', and a sub-action's depends only on who does it, so instead of
329 Q-values it estimates the few tens of (sub-agent, sub-action) duration distributions from every
sub-action's duration each step shows (the environment's `last_durations`), and acts greedily on
policy iteration over optimistic estimates (a pair never tried takes no time, a tried one its
mean less one standard error, of a spread that counts a prior 1 s² as one observation), replanning
after every step. Same seeds, metrics and cells as
table 5.8 (`median (converged / seeds)`); the Q-learning and Delayed Q-learning rows are table
5.8's runs. Regret: eq. 5.9's L_K at K = 200, mean over the seeds.""",
    "event-intro": """The thesis' MDP is synchronous: a step lasts as long as its slowest sub-action and whoever
finished early waits (§4.4). `twin/events.py` compiles the same graph into an event-driven model: a
sub-agent starts its next sub-action as soon as it is free and the precedences allow (the same
rules: a robot's arms together for a bimanual sub-action, alternatives, joins; a join may run
while other branches work). `yumi-cell plan --dispatch event` searches its states (WIP, sub-actions
in progress and their remaining time) for the exact optimum; the tests check it against an
independent CP-SAT model of the workflow (OR-Tools), on the shaker and on generated workflows.""",
    "event": """- The gain is the waiting that steps impose. In a step a branch advances by one sub-action, so a
  sub-agent's two short sub-actions in a row take two steps: with the calibrated durations the
  event-driven optimum keeps the synchronous one's assignment, and the right arm's Place_C2 and
  Press_Leash both fit beside the human's Press_Glass; synchronously Press_Leash takes a step of its
  own (step 3), in which the human waits.
  At table 5.1's means the event-driven optimum also assigns differently (the human places the
  manual, the left arm's time going to the bimanual sub-actions).
- Sampled durations favour event-driven dispatch further: a step waits for the longest of its
  draws, an event-driven schedule only where a sub-action needs another's result or its sub-agent.
- In the cell (`python3 scripts/bench_playback.py`: 6 products each, the same seed), both
  schedules play complete and boxed; the event-driven cycle is the shorter one.
""",
    "model-based": """- Every seed converges at both variances, in tens of episodes rather than hundreds: each step
  informs every pair it shows, and optimism tries each schedule that might be faster only until
  its sub-actions' estimates rule it out.
- The learning-phase working time and the regret fall with the episodes, an order of magnitude
  and more below both thesis learners'. The median hides a tail: a few seeds go on switching
  between schedules whose expected cycle times lie within tenths of a second of each other until
  their estimates separate them (the slowest seeds in `train --json`'s `episodes_to_optimal`).""",
}

if __name__ == "__main__":
    sys.exit(main())
