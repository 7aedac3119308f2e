"""Sub-action duration tables (TOML, design.md) and the rewards they give the MDP's actions.

The reward of an action is minus its duration, the longest of its sub-actions (thesis §4.4): the
expected one from the means, or a sample with each sub-action drawn from a Gaussian truncated at 0.
"""

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from twin.errors import DurationsError, YumiCellError
from twin.inputs import read_toml
from twin.mdp import WAIT, AssemblyMDP, robot_arms

# Bounds of a duration: a sum over any schedule, a Q-value or a whole learning run stays far from
# float overflow (1e308 means made the greedy path fail), and 1e6 s is 11 days for one sub-action.
MAX_MEAN_S = 1e6
MAX_VAR_S2 = 1e6
DURATION_BOUNDS = {"mean": (MAX_MEAN_S, "s"), "var": (MAX_VAR_S2, "s²")}
# A row is under 60 bytes (the shaker's calibrated table: 26 rows in 1.5 kB): 4 MiB holds some 70,000
# (sub-action, sub-agent) pairs, far more than a cell's workflow has.
MAX_DURATIONS_BYTES = 4 * 2**20


@dataclass(frozen=True)
class Duration:
    """Mean and variance of one sub-agent's duration for one sub-action, in s and s²."""

    mean: float
    var: float


@dataclass(frozen=True)
class DurationTable:
    """Durations keyed by (sub-action, sub-agent); `Wait` is implicit (0 s, no variance)."""

    source: str
    entries: dict[tuple[str, str], Duration]

    def with_variance(self, agents: set[str], var: float) -> "DurationTable":
        """The same means, with variance `var` for every entry of the given sub-agents."""
        try:
            var = duration_value(var, "var")
        except ValueError as error:
            raise YumiCellError(f"the human variance {error}") from None
        return replace(self, entries={
            key: Duration(d.mean, var) if key[1] in agents else d for key, d in self.entries.items()})


def duration_value(value: object, field: str) -> float:
    """`value` checked as a `mean` (s) or a `var` (s²): a finite real number from 0 to its bound.

    Raises ValueError saying what the value must be (the caller names where it came from).
    """
    bound, unit = DURATION_BOUNDS[field]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            isinstance(value, float) and not math.isfinite(value)):
        raise ValueError(f"must be a finite number, got {_shown(value)}")
    if value < 0:
        raise ValueError(f"must be >= 0, got {_shown(value)}")
    # Compared before any conversion to float: an integer such as 10**400 has no float.
    if value > bound:
        raise ValueError(f"must be at most {bound:.0f} {unit} (so that sums over a schedule stay "
                         f"finite), got {_shown(value)}")
    return float(value)


def _shown(value: object) -> str:
    text = f"{value:g}" if isinstance(value, float) else repr(value)
    return text if len(text) <= 24 else f"{text[:12]}... ({len(text)} characters)"


def _number(value: object, path: str, element: str, field: str) -> float:
    try:
        return duration_value(value, field)
    except ValueError as error:
        raise DurationsError(path, f"'{field}' {error}", element) from None


def read_durations(path: str | Path) -> DurationTable:
    """Read a durations TOML file: one table per sub-action, `Agent = { mean = s, var = s² }`."""
    path = str(path)
    document = read_toml(path, lambda message: DurationsError(path, message), MAX_DURATIONS_BYTES, "durations table")
    entries: dict[tuple[str, str], Duration] = {}
    for sub_action, agents in document.items():
        if sub_action == WAIT:
            raise DurationsError(path, f"{WAIT} is implicit (0 s, no variance): remove this table",
                                 f"[{sub_action}]")
        if not isinstance(agents, dict):
            raise DurationsError(path, "expected a table of sub-agents", f"[{sub_action}]")
        for agent, spec in agents.items():
            element = f"[{sub_action}] {agent}"
            if not isinstance(spec, dict) or set(spec) != {"mean", "var"}:
                raise DurationsError(path, "expected { mean = seconds, var = seconds² }", element)
            entries[(sub_action, agent)] = Duration(_number(spec["mean"], path, element, "mean"),
                                                    _number(spec["var"], path, element, "var"))
    if not entries:
        raise DurationsError(path, "no durations in the file")
    return DurationTable(source=path, entries=entries)


def human_agents(mdp: AssemblyMDP) -> set[str]:
    """Sub-agents that are not arms of a robot: the ones a human variance applies to."""
    return set(mdp.sub_agents) - set(robot_arms(mdp.sub_agents))


@dataclass(frozen=True)
class RewardModel:
    """Per action and sub-agent, duration mean and standard deviation (0 for `Wait`)."""

    mean: np.ndarray
    std: np.ndarray

    @property
    def expected_duration(self) -> np.ndarray:
        """Duration of each action from the means: the longest of its sub-actions."""
        return self.mean.max(axis=1)

    @property
    def expected_reward(self) -> np.ndarray:
        return -self.expected_duration

    def sample_durations(self, action: int, rng: np.random.Generator) -> np.ndarray:
        """One draw of every sub-agent's duration for `action`, truncated at zero by resampling."""
        return truncated_normal(self.mean[action], self.std[action], rng)

    def per_sub_action(self, mdp: AssemblyMDP) -> dict[tuple[str, str], tuple[float, float]]:
        """(mean, standard deviation) of each (sub-action, sub-agent), read back from the actions."""
        return {(mdp.sub_actions[index], mdp.sub_agents[k]): (float(self.mean[a, k]), float(self.std[a, k]))
                for (a, k), index in np.ndenumerate(mdp.action_table) if index}


def truncated_normal(mean: np.ndarray, std: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw per entry of a Gaussian truncated at zero (by resampling the negative ones)."""
    draw = mean + std * rng.standard_normal(mean.shape[0])
    negative = draw < 0
    while negative.any():
        draw[negative] = mean[negative] + std[negative] * rng.standard_normal(int(negative.sum()))
        negative = draw < 0
    return draw


def _executors(mdp: AssemblyMDP) -> dict[str, list[str]]:
    """The sub-agents that `mdp` lets execute each sub-action, in the workflow's order."""
    executing = {(int(index), k) for row in mdp.action_table for k, index in enumerate(row) if index}
    return {name: [agent for k, agent in enumerate(mdp.sub_agents) if (i, k) in executing]
            for i, name in enumerate(mdp.sub_actions) if name != WAIT}


def check_coverage(mdp: AssemblyMDP, table: DurationTable, agents: set[str] | None = None,
                   whose: str = "") -> None:
    """The table lists exactly the (sub-action, sub-agent) pairs the MDP uses, neither fewer nor more;
    with `agents`, only those sub-agents' pairs (`whose` says which in the error: "human")."""
    executors = {name: [agent for agent in executing if agents is None or agent in agents]
                 for name, executing in _executors(mdp).items()}
    # Every number in the file must be used: a misspelt name would silently drop the user's duration.
    for name, agent in table.entries:
        if name not in executors:
            raise DurationsError(table.source, f"sub-action is not in workflow {mdp.source}",
                                 f"[{name}]")
        who = ", ".join(executors[name]) or f"no {whose} sub-agent"
        if agent not in mdp.sub_agents:
            raise DurationsError(table.source, f"sub-agent {agent} is not in workflow {mdp.source} "
                                               f"({', '.join(mdp.sub_agents)}): {name} is executed "
                                               f"by {who}", f"[{name}] {agent}")
        if agents is not None and agent not in agents:
            raise DurationsError(table.source, f"{agent} is not a {whose} sub-agent of workflow {mdp.source}: "
                                               f"this table lists only {whose} durations", f"[{name}] {agent}")
        if agent not in executors[name]:
            raise DurationsError(table.source, f"workflow {mdp.source} does not let {agent} execute "
                                               f"{name} (only {who}), so this duration would be "
                                               f"unused", f"[{name}] {agent}")
    for name, executing in executors.items():
        for agent in executing:
            if (name, agent) not in table.entries:
                raise DurationsError(table.source, f"no duration for sub-agent {agent}, which "
                                                   f"workflow {mdp.source} lets execute it",
                                     f"[{name}]")


def reward_model(mdp: AssemblyMDP, table: DurationTable, human_var: float | None = None) -> RewardModel:
    """Durations of every action of `mdp`: the table must list exactly the (sub-action, sub-agent)
    pairs the MDP uses, neither fewer nor more."""
    if human_var is not None:
        table = table.with_variance(human_agents(mdp), human_var)
    check_coverage(mdp, table)
    mean = np.zeros(mdp.action_table.shape)
    var = np.zeros(mdp.action_table.shape)
    for (a, k), index in np.ndenumerate(mdp.action_table):
        if index != 0:
            duration = table.entries[(mdp.sub_actions[index], mdp.sub_agents[k])]
            mean[a, k], var[a, k] = duration.mean, duration.var
    return RewardModel(mean=mean, std=np.sqrt(var))
