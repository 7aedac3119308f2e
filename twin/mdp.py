"""The assembly MDP compiled from the graph of gstates (thesis §6.2 step 3, algorithms 7–12).

A state is a WIP: one position (a completed gstate, or the branch's start) per open independent
branch. An action is a vector with one sub-action per sub-agent (`Wait` when idle). In one step at
most one sub-action starts in each independent branch, the selected arms of one robot execute a
sub-action together, and a panel that joins branches is never combined with another sub-action.
Transitions are deterministic; the null WIP is the initial state and the finished product absorbs.
"""

import re
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import WorkflowError
from twin.graph import WorkflowGraph, build_graph, count_wips
from twin.workflow import WAIT, Panel, read_workflow

# Beyond a few hundred thousand WIPs the tables of the learners no longer fit a laptop's memory.
DEFAULT_MAX_STATES = 200_000
_ARM_NAME = re.compile(r"(?P<robot>.+?)(?P<side>[RL])")

Frontier = tuple[tuple[int, int], ...]  # (branch id, position gstate id), sorted by branch


def robot_arms(sub_agents: tuple[str, ...]) -> dict[str, str]:
    """Sub-agents that are arms of one robot, mapped to the robot: `<robot>R` and `<robot>L` both
    present (YuMiR and YuMiL are the two arms of YuMi, design.md); every other sub-agent is alone."""
    arms: dict[str, str] = {}
    for agent in sub_agents:
        match = _ARM_NAME.fullmatch(agent)
        if match:
            twin_side = "L" if match["side"] == "R" else "R"
            if match["robot"] + twin_side in sub_agents:
                arms[agent] = match["robot"]
    return arms


def executor_groups(panel: Panel, arms: dict[str, str]) -> list[tuple[str, ...]]:
    """Who can execute a panel: each robot with all its selected arms together, each other agent alone."""
    groups: dict[str, list[str]] = {}
    for agent in panel.selected:
        groups.setdefault(arms.get(agent, "agent:" + agent), []).append(agent)
    return [tuple(members) for members in groups.values()]


@dataclass(frozen=True)
class AssemblyMDP:
    """The compiled MDP as plain arrays for the scheduler.

    `action_table[a, k]` indexes `sub_actions` for sub-agent k (0 is `Wait`). `transitions` holds one
    row (state, action, next state) per admissible pair, sorted by state then action: a dense
    [states, actions] table would be quadratic in a long chain of panels. `successor[s, a]`, the
    dense view (-1 where action a is not admissible in state s), is built on first use.
    """

    sub_agents: tuple[str, ...]
    sub_actions: tuple[str, ...]
    action_table: np.ndarray
    transitions: np.ndarray
    initial_state: int
    absorbing_state: int
    state_labels: tuple[str, ...]
    branches: int
    source: str
    page: str = "1"  # the page of the drawing it was compiled from
    ignored_pages: tuple[str, ...] = ()  # the drawing's other pages, when none was asked for
    # The graph it was compiled from: the event-driven twin (twin/events.py) starts from it.
    graph: WorkflowGraph | None = field(default=None, repr=False, compare=False)

    @cached_property
    def successor(self) -> np.ndarray:
        """Dense [states, actions]: the next state, or -1 where the action is not admissible."""
        dense = np.full((self.n_states, self.n_actions), -1, dtype=np.int32)
        state, action, nxt = self.transitions.T
        dense[state, action] = nxt
        return dense

    @cached_property
    def _row_starts(self) -> np.ndarray:
        return np.searchsorted(self.transitions[:, 0], np.arange(self.n_states + 1))

    @property
    def admissible(self) -> np.ndarray:
        """Boolean mask [states, actions] of the admissible actions."""
        return self.successor >= 0

    @property
    def n_states(self) -> int:
        return len(self.state_labels)

    @property
    def n_actions(self) -> int:
        return len(self.action_table)

    @property
    def n_state_action_pairs(self) -> int:
        return len(self.transitions)

    def admissible_actions(self, state: int) -> np.ndarray:
        """Indices of the actions admissible in `state`, in increasing order."""
        return self.transitions[self._row_starts[state]:self._row_starts[state + 1], 1].copy()

    def restricted(self, allowed: np.ndarray) -> "AssemblyMDP":
        """The same states and actions with only the pairs where `allowed[state, action]` is set."""
        keep = allowed[self.transitions[:, 0], self.transitions[:, 1]]
        return replace(self, transitions=self.transitions[keep])

    def action_vector(self, action: int) -> tuple[str, ...]:
        """The sub-action of each sub-agent for an action index."""
        return tuple(self.sub_actions[i] for i in self.action_table[action])

    def action_label(self, action: int) -> str:
        return "[" + ", ".join(self.action_vector(action)) + "]"

    def summary(self) -> dict[str, Any]:
        """The counts that `yumi-cell compile` reports."""
        return {
            "workflow": self.source,
            "page": self.page,
            "sub_agents": list(self.sub_agents),
            "branches": self.branches,
            "states": self.n_states,
            "actions": self.n_actions,
            "state_action_pairs": self.n_state_action_pairs,
        }

    def to_json(self) -> dict[str, Any]:
        """The whole MDP: counts, the action vectors, the WIP of each state and every transition."""
        return {
            **self.summary(),
            "sub_actions": list(self.sub_actions),
            "initial_state": self.initial_state,
            "absorbing_state": self.absorbing_state,
            "state_labels": list(self.state_labels),
            "action_vectors": [list(self.action_vector(a)) for a in range(self.n_actions)],
            "transitions": self.transitions.tolist(),
        }


@dataclass(frozen=True)
class Option:
    """One sub-action that can start from a WIP: the panel, its executors, the branches it holds
    while it runs (its own, or the branches a join ends) and the position it completes."""

    panel: Panel
    group: tuple[str, ...]
    holds: tuple[int, ...]
    branch: int
    position: int

    def apply(self, frontier: dict[int, int]) -> dict[int, int]:
        """The WIP once this sub-action has ended."""
        after = {b: g for b, g in frontier.items() if b not in self.holds}
        after[self.branch] = self.position
        return after


def step_options(graph: WorkflowGraph, frontier: dict[int, int], arms: dict[str, str]
                 ) -> tuple[dict[int, list[Option]], list[Option]]:
    """Per branch of `frontier`, the sub-actions that may start in it; and the joins that may start
    (all their inputs' positions in `frontier`). A branch left out of `frontier` starts nothing."""
    gstates = graph.gstates
    per_branch: dict[int, list[Option]] = {}
    joins: list[Option] = []
    fired: set[int] = set()
    for branch, position in frontier.items():
        here = gstates[position]
        options = per_branch.setdefault(branch, [])
        for nxt_id in here.outputs:
            nxt = gstates[nxt_id]
            if nxt.is_join:
                ready = all(frontier.get(gstates[p].branch) == p for p in nxt.inputs)
                if ready and nxt_id not in fired:
                    fired.add(nxt_id)
                    holds = tuple(sorted({gstates[p].branch for p in nxt.inputs}))
                    panel = nxt.panels[0]
                    joins.extend(Option(panel, group, holds, nxt.branch, nxt_id)
                                 for group in executor_groups(panel, arms))
                continue
            for panel in nxt.panels:
                needs = nxt.panel_inputs[panel.id]
                if position in needs or (here.is_object and not needs):
                    options.extend(Option(panel, group, (branch,), branch, nxt_id)
                                   for group in executor_groups(panel, arms))
    return per_branch, joins


def _combinations(options: list[list[Option]], used: frozenset[str] = frozenset()
                  ) -> Iterator[tuple[Option, ...]]:
    """Every choice of at most one option per branch whose executors are disjoint. Pruned as it
    goes, so that the work follows the (few) valid choices, not the product over branches."""
    if not options:
        yield ()
        return
    first, rest = options[0], options[1:]
    yield from _combinations(rest, used)
    for option in first:
        if used.isdisjoint(option.group):
            for tail in _combinations(rest, used | set(option.group)):
                yield (option, *tail)


def _actions_from(graph: WorkflowGraph, frontier: dict[int, int], arms: dict[str, str],
                  agent_index: dict[str, int]) -> list[tuple[tuple[str, ...], dict[int, int]]]:
    per_branch, joins = step_options(graph, frontier, arms)
    # A join starts alone (thesis §6.2); sub-actions in different branches move each its own branch.
    combos: list[tuple[Option, ...]] = [(join,) for join in joins]
    combos += [chosen for chosen in _combinations([o for o in per_branch.values() if o]) if chosen]
    results = []
    for chosen in combos:
        vector = [WAIT] * len(agent_index)
        for option in chosen:
            for agent in option.group:
                vector[agent_index[agent]] = option.panel.name
        after = frontier
        for option in chosen:
            after = option.apply(after)
        results.append((tuple(vector), after))
    return results


def _label(graph: WorkflowGraph, frontier: Frontier) -> str:
    return "(" + ", ".join(graph.gstates[g].name for _, g in frontier) + ")"


def build_mdp(graph: WorkflowGraph, max_states: int = DEFAULT_MAX_STATES) -> AssemblyMDP:
    """Enumerate every WIP reachable from the null WIP, and the actions linking them; refused
    before any work when the WIPs would be more than `max_states`."""
    workflow = graph.workflow
    states = count_wips(graph)
    if states > max_states:
        raise WorkflowError(workflow.path, f"the MDP would have {states:,} states (WIPs: the product "
                                           f"of the positions of {len(graph.leaf_branches)} "
                                           f"independent branches), more than the limit of "
                                           f"{max_states:,}; raise it with --max-states N")
    arms = robot_arms(workflow.sub_agents)
    agent_index = {agent: k for k, agent in enumerate(workflow.sub_agents)}
    initial: Frontier = tuple(sorted((b.id, b.start) for b in graph.leaf_branches))
    final: Frontier = ((graph.gstates[graph.root].branch, graph.root),)

    index: dict[Frontier, int] = {initial: 0}
    order: list[Frontier] = [initial]
    edges: list[dict[tuple[str, ...], int]] = []
    queue = deque([initial])
    while queue:
        frontier = queue.popleft()
        moves: dict[tuple[str, ...], int] = {}
        for vector, after in _actions_from(graph, dict(frontier), arms, agent_index):
            key: Frontier = tuple(sorted(after.items()))
            if key not in index:
                index[key] = len(order)
                order.append(key)
                queue.append(key)
            if moves.get(vector, index[key]) != index[key]:
                raise WorkflowError(workflow.path, f"action [{', '.join(vector)}] from WIP "
                                                   f"{_label(graph, frontier)} leads to two different "
                                                   "WIPs; join the panels with a connector or rename one")
            moves[vector] = index[key]
        if not moves and frontier != final:
            raise WorkflowError(workflow.path, f"WIP {_label(graph, frontier)} is a dead end: no "
                                               "sub-action can start and the product is not finished")
        edges.append(moves)
    if final not in index:
        raise WorkflowError(workflow.path, "the finished product is never reached")

    sub_actions = (WAIT, *dict.fromkeys(p.name for p in workflow.panels))
    sub_index = {name: i for i, name in enumerate(sub_actions)}
    vectors = sorted({v for moves in edges for v in moves},
                     key=lambda v: (sum(n != WAIT for n in v), [sub_index[n] for n in v]))
    action_of = {v: a for a, v in enumerate(vectors)}
    action_table = np.array([[sub_index[n] for n in v] for v in vectors], dtype=np.int16)
    action_table = action_table.reshape(len(vectors), len(workflow.sub_agents))
    transitions = np.array(sorted((state, action_of[vector], nxt) for state, moves in enumerate(edges)
                                  for vector, nxt in moves.items()), dtype=np.int32).reshape(-1, 3)
    return AssemblyMDP(
        sub_agents=workflow.sub_agents, sub_actions=sub_actions, action_table=action_table,
        transitions=transitions, initial_state=0, absorbing_state=index[final],
        state_labels=tuple(_label(graph, f) for f in order), branches=len(graph.leaf_branches),
        source=workflow.path, page=workflow.page, ignored_pages=workflow.ignored_pages, graph=graph,
    )


def compile_workflow(path: str | Path, page: str | None = None,
                     max_states: int = DEFAULT_MAX_STATES) -> AssemblyMDP:
    """The single path from a drawing to its MDP: parse (one page: `page`, else the first), build
    the graph, build the MDP (at most `max_states` WIPs)."""
    return build_mdp(build_graph(read_workflow(path, page)), max_states)
