"""Dynamic assignment (thesis chapter 7): after every product the schedule is learned again on the
twin, whose human durations are the means of memories of what the human was measured doing.

One memory per human (sub-action, sub-agent): a FIFO of fixed length L, filled at first with L
copies of the table's mean (the static assignment); after each product, the durations the human took
for the sub-actions it did in that product enter their memories. The twin's durations are the
memories' means (the robot's as given, variances as the table's) and the learner runs on it from
scratch; its schedule is used for the next product. The reference is policy iteration on the true,
current durations, which the twin never sees.

The human tires: from product `after + 1` on, every human sub-action takes `factor` times its mean.
"""

import time
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from scheduler.experiments import DEFAULT_EPISODES, TrainingConfig, learn
from scheduler.metrics import is_optimal
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import expected_cycle_time
from twin.durations import Duration, DurationTable, RewardModel, human_agents, reward_model
from twin.errors import YumiCellError
from twin.mdp import WAIT, AssemblyMDP
from twin.parallel import parallel_map

TECHNIQUES = ("q-learning", "delayed-q", "policy-iteration")
# The learners as in thesis §5.2.2: Q-learning with strategy B-C and the averaged reward, Delayed
# Q-learning with m = 1, ε1 = 1; as many episodes as `train` gives them to converge in every seed.
LEARNER_CONFIGS = {
    "q-learning": TrainingConfig("q-learning", DEFAULT_EPISODES["q-learning"], "B-C", averaged_reward=True),
    "delayed-q": TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"]),
}


@dataclass(frozen=True)
class TiringHuman:
    """The true human: the table's durations, each human mean `factor` times longer from product
    `after + 1` on (a worker getting tired, modelled as a step, as in §7)."""

    table: DurationTable
    humans: frozenset[str]
    after: int
    factor: float

    def table_at(self, product: int) -> DurationTable:
        """The true durations during product `product` (1 is the first)."""
        if product <= self.after:
            return self.table
        return replace(self.table, entries={
            key: Duration(d.mean * self.factor, d.var) if key[1] in self.humans else d
            for key, d in self.table.entries.items()})


class Memories:
    """The twin's knowledge of the human: per human (sub-action, sub-agent) the last L durations."""

    def __init__(self, table: DurationTable, humans: frozenset[str], length: int) -> None:
        self.table = table
        self.memories = {key: deque([d.mean] * length, maxlen=length)
                         for key, d in table.entries.items() if key[1] in humans}

    def record(self, sub_action: str, agent: str, seconds: float) -> None:
        self.memories[(sub_action, agent)].append(seconds)

    def twin_table(self) -> DurationTable:
        """The table the twin learns on: each human mean replaced by its memory's mean."""
        return replace(self.table, entries={
            key: Duration(float(np.mean(self.memories[key])), d.var) if key in self.memories else d
            for key, d in self.table.entries.items()})


@dataclass(frozen=True)
class AdaptRun:
    """One test of one technique: per product, the schedule it used and that schedule's true
    expected cycle time, and the longest time it took to learn between two products."""

    technique: str
    memory: int
    test: int
    paths: list[tuple[int, ...]]
    cycle_times: list[float]
    learning_seconds: list[float]


def learn_schedule(mdp: AssemblyMDP, rewards: RewardModel, technique: str, seed: int) -> list[int]:
    """The schedule a technique learns on the twin: policy iteration's optimum, or a learner's
    greedy path after its episodes (a fresh learner each time)."""
    if technique == "policy-iteration":
        return reference_optimum(mdp, rewards).path
    return learn(mdp, rewards, LEARNER_CONFIGS[technique], seed).final_path


def adapt_run(mdp: AssemblyMDP, human: TiringHuman, human_var: float | None, technique: str, memory: int,
              products: int, test: int, seed: int) -> AdaptRun:
    """Products 1..`products`: learn on the twin, assemble with the true human, remember."""
    memories = Memories(human.table, human.humans, memory)
    streams = np.random.SeedSequence([seed, test, memory, TECHNIQUES.index(technique)])
    measure_seed, learn_seed = streams.generate_state(2)
    measurements = np.random.default_rng(int(measure_seed))
    learner_seeds = np.random.SeedSequence(int(learn_seed)).generate_state(products)
    paths, cycle_times, learning = [], [], []
    for product in range(1, products + 1):
        started = time.perf_counter()
        path = learn_schedule(mdp, reward_model(mdp, memories.twin_table(), human_var), technique,
                              int(learner_seeds[product - 1]))
        learning.append(time.perf_counter() - started)
        truth = reward_model(mdp, human.table_at(product), human_var)
        paths.append(tuple(path))
        cycle_times.append(expected_cycle_time(path, truth))
        # The product is assembled: every human sub-action of the schedule is timed.
        for action in path:
            durations = truth.sample_durations(action, measurements)
            for column, (agent, name) in enumerate(zip(mdp.sub_agents, mdp.action_vector(action))):
                if name != WAIT and agent in human.humans:
                    memories.record(name, agent, float(durations[column]))
    return AdaptRun(technique, memory, test, paths, cycle_times, learning)


def _adapt_task(task: tuple) -> AdaptRun:
    return adapt_run(*task)


def reference_cycle_times(mdp: AssemblyMDP, human: TiringHuman, human_var: float | None,
                          products: int) -> list[float]:
    """Policy iteration on the true durations of each product: the cycle time to follow."""
    return [reference_optimum(mdp, reward_model(mdp, human.table_at(p), human_var)).cycle_time
            for p in range(1, products + 1)]


@dataclass(frozen=True)
class TechniqueSummary:
    """One technique and memory over the tests, per product (§7, figure 7.2)."""

    technique: str
    memory: int
    mean_cycle_times: list[float]
    p_reference: list[float]
    within_tolerance: list[bool]


def summarise(runs: list[AdaptRun], reference: list[float], tolerance: float) -> list[TechniqueSummary]:
    """Mean true cycle time of the chosen schedules, the fraction of tests that chose one as good as
    the reference (its expected cycle time equal to the reference's), and whether the mean lies
    within `tolerance` of the reference, per technique, memory and product."""
    groups: dict[tuple[str, int], list[AdaptRun]] = {}
    for run in runs:
        groups.setdefault((run.technique, run.memory), []).append(run)
    summaries = []
    for (technique, memory), group in groups.items():
        cycles = np.array([run.cycle_times for run in group])  # (tests, products)
        means = cycles.mean(axis=0)
        summaries.append(TechniqueSummary(
            technique, memory, means.tolist(),
            [float(np.mean(is_optimal(cycles[:, p], reference[p]))) for p in range(cycles.shape[1])],
            [bool(abs(m - r) <= tolerance) for m, r in zip(means, reference)]))
    return summaries


def adapt(mdp: AssemblyMDP, table: DurationTable, techniques: list[str], memories: list[int], products: int,
          fatigue_after: int, fatigue: float, tests: int, human_var: float | None, seed: int,
          jobs: int) -> tuple[list[float], list[AdaptRun]]:
    """Every technique and memory, `tests` times each, over the sweep executor."""
    humans = frozenset(human_agents(mdp))
    if not humans:
        raise YumiCellError(f"workflow {mdp.source} has no human sub-agent to tire")
    human = TiringHuman(table, humans, fatigue_after, fatigue)
    tasks = [(mdp, human, human_var, technique, memory, products, test, seed)
             for technique in techniques for memory in memories for test in range(tests)]
    runs = parallel_map(_adapt_task, tasks, jobs, "adapt", "tests")
    return reference_cycle_times(mdp, human, human_var, products), runs
