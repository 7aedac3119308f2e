"""Dynamic assignment (thesis chapter 7): after every product the schedule is learned again on the
twin, whose human durations are what an estimator of the human (scheduler/human_model.py) makes of
what the human was measured doing.

The estimator is the thesis' FIFO memories (length L, filled at first with L copies of the table's
mean) or the shared-factor model with its change detector; after each product, the durations the
human took for the sub-actions it did in that product are recorded. The twin's durations are the
estimator's means (the robot's as given, variances as the table's) and the learner runs on it from
scratch; its schedule is used for the next product. The reference is policy iteration on the true,
current durations, which the twin never sees.

With the shared-factor model the schedule may give the human a sub-action on purpose, to measure it
(`probe_schedule`): one whose memory is not full (it forgot what it held at a detected change),
where the optimum would change if the sub-action were one standard deviation of the estimate
faster. The expected gain of knowing it, the saving per product in that case times its
probability (16 %) times the products a measurement serves (`probe_horizon`), is set against the
expected cost, what that schedule loses now at the estimates.

The human changes from product `after + 1` on: `step`, every human sub-action `factor` times its
mean from then on (a worker getting tired, as in §7); `drift`, the factor reached gradually over
`span` products; `recovery`, tired for `span` products and then fresh again (after a break).
"""

import time
from dataclasses import dataclass, field, replace

import numpy as np

from scheduler.experiments import DEFAULT_EPISODES, TrainingConfig, learn
from scheduler.human_model import SharedFactor, estimator
from scheduler.metrics import OPTIMAL_TOLERANCE_S
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import expected_cycle_time
from twin.durations import Duration, DurationTable, RewardModel, human_agents, reward_model
from twin.errors import YumiCellError
from twin.mdp import WAIT, AssemblyMDP
from twin.parallel import parallel_map

TECHNIQUES = ("q-learning", "delayed-q", "policy-iteration")
HUMAN_CHANGES = ("step", "drift", "recovery")
# The products a measurement of a sub-action is expected to serve, and the optimism (standard
# deviations) a probe tests: the truth lies at least that far below the estimate with P = Φ(-1).
DEFAULT_PROBE_HORIZON = 10
PROBE_OPTIMISM = 1.0
PROBE_PROBABILITY = 0.1587
# The learners as in thesis §5.2.2: Q-learning with strategy B-C and the averaged reward, Delayed
# Q-learning with m = 1, ε1 = 1; as many episodes as `train` gives them to converge in every seed.
LEARNER_CONFIGS = {
    "q-learning": TrainingConfig("q-learning", DEFAULT_EPISODES["q-learning"], "B-C", averaged_reward=True),
    "delayed-q": TrainingConfig("delayed-q", DEFAULT_EPISODES["delayed-q"]),
}


@dataclass(frozen=True)
class TiringHuman:
    """The true human: the table's durations, each human mean `factor_at(product)` times longer from
    product `after + 1` on: as a step, a drift over `span` products, or for `span` products only."""

    table: DurationTable
    humans: frozenset[str]
    after: int
    factor: float
    change: str = "step"
    span: int = 8

    def factor_at(self, product: int) -> float:
        """The human's slowdown during product `product` (1 is the first)."""
        since = product - self.after
        if since <= 0 or (self.change == "recovery" and since > self.span):
            return 1.0
        if self.change == "drift":
            return 1.0 + (self.factor - 1.0) * min(1.0, since / self.span)
        return self.factor

    def table_at(self, product: int) -> DurationTable:
        """The true durations during product `product`."""
        factor = self.factor_at(product)
        if factor == 1.0:
            return self.table
        return replace(self.table, entries={
            key: Duration(d.mean * factor, d.var) if key[1] in self.humans else d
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
    estimator: str = "fifo"
    probes: list[bool] = field(default_factory=list)  # per product: a schedule chosen to measure
    alarms: list[int] = field(default_factory=list)  # the products in which a change was detected


def learn_schedule(mdp: AssemblyMDP, rewards: RewardModel, technique: str, seed: int) -> list[int]:
    """The schedule a technique learns on the twin: policy iteration's optimum, or a learner's
    greedy path after its episodes (a fresh learner each time)."""
    if technique == "policy-iteration":
        return reference_optimum(mdp, rewards).path
    return learn(mdp, rewards, LEARNER_CONFIGS[technique], seed).final_path


def gives_human(mdp: AssemblyMDP, path: list[int], key: tuple[str, str]) -> bool:
    """Whether the schedule has the human `key[1]` do sub-action `key[0]`."""
    column = mdp.sub_agents.index(key[1])
    return any(mdp.action_vector(action)[column] == key[0] for action in path)


def probe_schedule(mdp: AssemblyMDP, estimates: SharedFactor, path: list[int], human_var: float | None,
                   horizon: int) -> list[int] | None:
    """A schedule that measures a human sub-action the estimates are unsure of, where its expected
    gain over `horizon` products outweighs its expected cost now (the module's docstring); None
    where none does."""
    table = estimates.twin_table()
    believed = reward_model(mdp, table, human_var)
    now = expected_cycle_time(path, believed)
    best, best_value = None, 0.0
    for key, memory in estimates.memories.items():
        if gives_human(mdp, path, key) or len(memory) == memory.maxlen:
            continue  # measured anyway, or known as well as a memory can know it: a probe would teach nothing
        fresh = table.entries[key]
        optimistic_mean = max(fresh.mean - PROBE_OPTIMISM * estimates.uncertainty(key), 0.0)
        optimistic_table = replace(table, entries={**table.entries, key: Duration(optimistic_mean, fresh.var)})
        optimistic = reward_model(mdp, optimistic_table, human_var)
        candidate = reference_optimum(mdp, optimistic).path
        if not gives_human(mdp, candidate, key):
            continue  # knowing it would change nothing
        saving = expected_cycle_time(path, optimistic) - expected_cycle_time(candidate, optimistic)
        value = horizon * PROBE_PROBABILITY * saving - (expected_cycle_time(candidate, believed) - now)
        if value > best_value:
            best, best_value = candidate, value
    return best


def adapt_run(mdp: AssemblyMDP, human: TiringHuman, human_var: float | None, technique: str, memory: int,
              products: int, test: int, seed: int, estimator_name: str = "fifo",
              probe_horizon: int = DEFAULT_PROBE_HORIZON) -> AdaptRun:
    """Products 1..`products`: learn on the twin, assemble with the true human, record."""
    estimates = estimator(estimator_name, human.table, human.humans, memory)
    streams = np.random.SeedSequence([seed, test, memory, TECHNIQUES.index(technique)])
    measure_seed, learn_seed = streams.generate_state(2)
    measurements = np.random.default_rng(int(measure_seed))
    learner_seeds = np.random.SeedSequence(int(learn_seed)).generate_state(products)
    paths, cycle_times, learning, probes, alarms = [], [], [], [], []
    for product in range(1, products + 1):
        started = time.perf_counter()
        path = learn_schedule(mdp, reward_model(mdp, estimates.twin_table(), human_var), technique,
                              int(learner_seeds[product - 1]))
        probe = (probe_schedule(mdp, estimates, path, human_var, probe_horizon)
                 if isinstance(estimates, SharedFactor) and probe_horizon > 0 else None)
        path = path if probe is None else probe
        learning.append(time.perf_counter() - started)
        truth = reward_model(mdp, human.table_at(product), human_var)
        paths.append(tuple(path))
        probes.append(probe is not None)
        cycle_times.append(expected_cycle_time(path, truth))
        # The product is assembled: every human sub-action of the schedule is timed.
        detected = len(estimates.alarms)
        for action in path:
            durations = truth.sample_durations(action, measurements)
            for column, (agent, name) in enumerate(zip(mdp.sub_agents, mdp.action_vector(action))):
                if name != WAIT and agent in human.humans:
                    estimates.record(name, agent, float(durations[column]))
        if len(estimates.alarms) > detected:
            alarms.append(product)
    return AdaptRun(technique, memory, test, paths, cycle_times, learning, estimator_name, probes, alarms)


def _adapt_task(task: tuple) -> AdaptRun:
    return adapt_run(*task)


def reference_cycle_times(mdp: AssemblyMDP, human: TiringHuman, human_var: float | None,
                          products: int) -> list[float]:
    """Policy iteration on the true durations of each product: the cycle time to follow."""
    return [reference_optimum(mdp, reward_model(mdp, human.table_at(p), human_var)).cycle_time
            for p in range(1, products + 1)]


@dataclass(frozen=True)
class TechniqueSummary:
    """One technique, estimator and memory over the tests, per product (§7, figure 7.2): the mean
    true cycle time, P(reference), within the tolerance, the fraction of tests that chose a schedule
    to measure, and the changes detected per test."""

    technique: str
    memory: int
    mean_cycle_times: list[float]
    p_reference: list[float]
    within_tolerance: list[bool]
    estimator: str = "fifo"
    probing: list[float] = field(default_factory=list)
    alarms_per_test: float = 0.0


def summarise(runs: list[AdaptRun], reference: list[float], tolerance: float) -> list[TechniqueSummary]:
    """Mean true cycle time of the chosen schedules, the fraction of tests that chose one as good as
    the reference (its expected cycle time at most the reference's), and whether the mean lies
    at most `tolerance` above the reference, per technique, estimator, memory and product. At most,
    not equal: the reference is policy iteration's discounted optimum (γ = 0.99, §4.4), and a
    schedule a little shorter in undiscounted time may exist (the tired shaker's: 50.09 s against
    50.28 s)."""
    groups: dict[tuple[str, str, int], list[AdaptRun]] = {}
    for run in runs:
        groups.setdefault((run.technique, run.estimator, run.memory), []).append(run)
    summaries = []
    for (technique, estimator_name, memory), group in groups.items():
        cycles = np.array([run.cycle_times for run in group])  # (tests, products)
        means = cycles.mean(axis=0)
        summaries.append(TechniqueSummary(
            technique, memory, means.tolist(),
            [float(np.mean(cycles[:, p] <= reference[p] + OPTIMAL_TOLERANCE_S)) for p in range(cycles.shape[1])],
            [bool(m - r <= tolerance) for m, r in zip(means, reference)], estimator_name,
            np.mean([run.probes for run in group], axis=0).tolist(),
            float(np.mean([len(run.alarms) for run in group]))))
    return summaries


def adapt(mdp: AssemblyMDP, human: TiringHuman, techniques: list[str], estimators: list[str], memories: list[int],
          products: int, tests: int, human_var: float | None, seed: int, jobs: int,
          probe_horizon: int = DEFAULT_PROBE_HORIZON) -> tuple[list[float], list[AdaptRun]]:
    """Every technique, estimator and memory, `tests` times each, over the sweep executor."""
    tasks = [(mdp, human, human_var, technique, memory, products, test, seed, name, probe_horizon)
             for technique in techniques for name in estimators for memory in memories for test in range(tests)]
    runs = parallel_map(_adapt_task, tasks, jobs, "adapt", "tests")
    return reference_cycle_times(mdp, human, human_var, products), runs


def tiring_human(mdp: AssemblyMDP, table: DurationTable, after: int, factor: float, change: str = "step",
                 span: int = 8) -> TiringHuman:
    """The workflow's human sub-agents changing as `change` says; refused where it has none."""
    humans = frozenset(human_agents(mdp))
    if not humans:
        raise YumiCellError(f"workflow {mdp.source} has no human sub-agent to tire")
    return TiringHuman(table, humans, after, factor, change, span)
