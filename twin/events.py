"""The event-driven twin: the compiled workflow with each sub-agent starting its next sub-action as
soon as it is free and the precedences allow, instead of the synchronous steps of thesis §4.4, where
a step lasts as long as its slowest sub-action and whoever finished early waits.

It is compiled from the same graph of gstates as the MDP and uses its rules (`twin.mdp.step_options`):
a sub-action starts in a branch whose position is completed (a join once all its branches are),
a branch runs one sub-action at a time, a robot's selected arms execute a sub-action together, and
each sub-agent does one sub-action at a time. Unlike a synchronous step, a join may run while other
branches work: nothing in the cell stops it, so every synchronous schedule is one of this twin's.

A state is the WIP plus the sub-actions in progress with their remaining time at the expected
durations. Decisions are taken when something ends (and at the start): an optimal schedule never
needs to start a sub-action at any other instant (it could start at the last such instant before),
so a shortest-path search over these states gives the exact optimum.
"""

import heapq
import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from twin.durations import RewardModel
from twin.errors import YumiCellError
from twin.graph import WorkflowGraph
from twin.mdp import AssemblyMDP, Option, robot_arms, step_options

# The search visits about 10,000 states a second (3 branches of 6 panels: 9,881 states in 1 s on a
# 2-core machine): the default stops it after a few minutes; the synchronous MDP still answers.
DEFAULT_MAX_SEARCH_STATES = 2_000_000
# Remaining times are rounded to this (s) in a state's key: sums of floats that should be equal
# (3.2 + 2.1 against 5.3) must meet in one state.
_TIME_DIGITS = 9
_TIME_RESOLUTION = 10.0 ** -_TIME_DIGITS

Running = tuple[tuple[Option, float], ...]  # (sub-action in progress, remaining s), in a fixed order
State = tuple[tuple[tuple[int, int], ...], Running]  # (completed positions by branch, running)


@dataclass(frozen=True)
class ScheduledSubAction:
    """One sub-action of an event-driven schedule: who executes it (both arms of a bimanual one),
    when it starts and ends at the expected durations, and the sub-actions (indices) it waits for:
    those that completed the positions it starts from and each of its sub-agents' previous one."""

    sub_action: str
    agents: tuple[str, ...]
    start: float
    end: float
    after: tuple[int, ...]


@dataclass(frozen=True)
class EventSchedule:
    """Sub-actions in the order they were started in (what `after` indexes); `states_searched` by
    the search that found it (0: a schedule given and checked)."""

    entries: tuple[ScheduledSubAction, ...]
    states_searched: int

    @property
    def cycle_time(self) -> float:
        return max(entry.end for entry in self.entries)

    def dispatched_cycle_time(self, durations: list[float]) -> float:
        """The cycle when entry k lasts `durations[k]` and each starts once what it waits for has
        ended: the schedule executed with other durations than the expected ones."""
        return max(earliest_ends([e.after for e in self.entries], durations))

    def to_json(self) -> list[dict[str, Any]]:
        """One entry per sub-agent and sub-action (a bimanual sub-action: one per arm), by start."""
        # Sums of durations: rounded to the search's time resolution, not printed with their float noise.
        return [{"agent": agent, "sub_action": entry.sub_action, "start": round(entry.start, _TIME_DIGITS),
                 "end": round(entry.end, _TIME_DIGITS)}
                for entry in sorted(self.entries, key=lambda e: e.start) for agent in entry.agents]

    def wait_times(self, agents: tuple[str, ...]) -> dict[str, float]:
        """Per sub-agent, the part of the cycle it does no sub-action."""
        busy = {agent: 0.0 for agent in agents}
        for entry in self.entries:
            for agent in entry.agents:
                busy[agent] += entry.end - entry.start
        return {agent: self.cycle_time - seconds for agent, seconds in busy.items()}


class EventTwin:
    """The event-driven model of a compiled workflow at given mean durations."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel) -> None:
        if mdp.graph is None:
            raise ValueError("the MDP was not compiled from a workflow graph")
        self.graph: WorkflowGraph = mdp.graph
        self.arms = robot_arms(mdp.sub_agents)
        self.means = {key: mean for key, (mean, _) in rewards.per_sub_action(mdp).items()}
        root = self.graph.gstates[self.graph.root]
        self.final = ((root.branch, root.id),)
        self.initial: State = (tuple(sorted((b.id, b.start) for b in self.graph.leaf_branches)), ())

    def duration(self, option: Option) -> float:
        """A sub-action lasts as long as the longest of its executors (a bimanual one: both arms)."""
        return max(self.means[(option.panel.name, agent)] for agent in option.group)

    def state_after(self, positions: tuple[tuple[int, int], ...], running: tuple[tuple[Option, float], ...]) -> State:
        """The search's state of a WIP with sub-actions running for so many seconds: each expected to
        end when its expected duration is up, or at once where it has run longer than that."""
        remaining = ((option, round(max(self.duration(option) - elapsed, _TIME_RESOLUTION), _TIME_DIGITS))
                     for option, elapsed in running)
        return positions, tuple(sorted(remaining, key=_option_key))

    def startable(self, state: State) -> list[Option]:
        """The sub-actions that may start now: in a branch not running one, by sub-agents not busy."""
        positions, running = state
        held = {branch for option, _ in running for branch in option.holds}
        busy = {agent for option, _ in running for agent in option.group}
        idle = {branch: position for branch, position in positions if branch not in held}
        per_branch, joins = step_options(self.graph, idle, self.arms)
        options = [o for branch_options in per_branch.values() for o in branch_options] + joins
        return [o for o in options if busy.isdisjoint(o.group)]

    def decisions(self, state: State) -> Iterator[tuple[Option, ...]]:
        """Every set of sub-actions that can start together now, with disjoint sub-agents and
        branches; the empty set only while something runs (else nothing would ever end)."""
        options = self.startable(state)

        def chosen(start: int, agents: frozenset[str], branches: frozenset[int]
                   ) -> Iterator[tuple[Option, ...]]:
            yield ()
            for k in range(start, len(options)):
                option = options[k]
                if agents.isdisjoint(option.group) and branches.isdisjoint(option.holds):
                    for rest in chosen(k + 1, agents | set(option.group), branches | set(option.holds)):
                        yield (option, *rest)

        for decision in chosen(0, frozenset(), frozenset()):
            if decision or state[1]:
                yield decision

    def advance(self, state: State, started: tuple[Option, ...]) -> tuple[State, float]:
        """Start `started`, run until the next sub-action ends: the next state and the time that took."""
        positions, running = state
        now = [*running, *((option, self.duration(option)) for option in started)]
        step = min(remaining for _, remaining in now)
        ended = tuple(option for option, remaining in now if remaining - step <= _TIME_RESOLUTION)
        frontier = dict(positions)
        for option in ended:
            frontier = option.apply(frontier)
        still = tuple(sorted(((option, round(remaining - step, _TIME_DIGITS)) for option, remaining in now
                              if option not in ended), key=_option_key))
        return (tuple(sorted(frontier.items())), still), step

    def is_final(self, state: State) -> bool:
        return state[0] == self.final and not state[1]

    def optimal_schedule(self, max_states: int = DEFAULT_MAX_SEARCH_STATES) -> EventSchedule:
        """The shortest cycle at the expected durations (uniform-cost search over the states) and
        the schedule that gives it; refused when more than `max_states` states would be searched."""
        final, best, parent = self._search(self.initial, max_states)
        return self._schedule(final, best, parent)

    def best_decision(self, state: State, max_states: int = DEFAULT_MAX_SEARCH_STATES) -> tuple[Option, ...]:
        """What to start now in `state` (what runs given with its expected remaining time) on a
        shortest way from it to the finished product."""
        final, _, parent = self._search(state, max_states)
        decision: tuple[Option, ...] = ()
        while final != state:
            final, decision = parent[final]
        return decision

    def _search(self, start: State, max_states: int
                ) -> tuple[State, dict[State, float], dict[State, tuple[State, tuple[Option, ...]]]]:
        """Uniform-cost search from `start`: the final state it reached first, the time to each
        state seen and, per state, the state before it and what started there."""
        counter = itertools.count()  # ties broken by insertion: the search is deterministic
        best = {start: 0.0}
        parent: dict[State, tuple[State, tuple[Option, ...]]] = {}  # the state before, what started
        frontier = [(0.0, next(counter), start)]
        while frontier:
            elapsed, _, state = heapq.heappop(frontier)
            if elapsed > best[state]:
                continue
            if self.is_final(state):
                return state, best, parent
            for decision in self.decisions(state):
                nxt, step = self.advance(state, decision)
                time = elapsed + step
                if time < best.get(nxt, float("inf")):
                    if nxt not in best and len(best) >= max_states:
                        raise YumiCellError(f"the event-driven search of {self.graph.workflow.path} passed "
                                            f"{max_states:,} states; raise the limit with --max-search-states N "
                                            "or plan with --dispatch steps")
                    best[nxt] = time
                    parent[nxt] = (state, decision)
                    heapq.heappush(frontier, (time, next(counter), nxt))
        raise YumiCellError(f"{self.graph.workflow.path}: the finished product is never reached")

    def _schedule(self, final: State, best: dict[State, float],
                  parent: dict[State, tuple[State, tuple[Option, ...]]]) -> EventSchedule:
        started: list[Option] = []  # last decision first
        state = final
        while state in parent:
            before, decision = parent[state]
            started += reversed(decision)
            state = before
        return EventSchedule(self._entries(started[::-1]), len(best))

    def _entries(self, started: list[Option]) -> tuple[ScheduledSubAction, ...]:
        """The entries of sub-actions started in this order, each with the entries it waits for and
        started as soon as they have ended (what the cell does; an optimum stays one: a sub-action
        the search started later than that could as well have started then)."""
        waits: list[tuple[int, ...]] = []
        completed_by: dict[int, int] = {}  # gstate → entry that completed it
        last_of: dict[str, int] = {}  # sub-agent → its latest entry
        positions = dict(self.initial[0])
        for index, option in enumerate(started):
            # Where it starts from: its branch's position, or each branch a join ends.
            after = {completed_by[positions[b]] for b in option.holds if positions[b] in completed_by}
            after |= {last_of[agent] for agent in option.group if agent in last_of}
            waits.append(tuple(sorted(after)))
            completed_by[option.position] = index
            for agent in option.group:
                last_of[agent] = index
            positions = option.apply(positions)
        durations = [self.duration(option) for option in started]
        ends = earliest_ends(waits, durations)
        return tuple(ScheduledSubAction(option.panel.name, option.group, end - duration, end, after)
                     for option, after, duration, end in zip(started, waits, durations, ends))

    def replay(self, planned: list[tuple[str, tuple[str, ...], float, str]], where: str) -> EventSchedule:
        """A schedule given as (sub-action, sub-agents, start, label) checked against the workflow:
        each must be able to start at its time, the sub-actions before it lasting their expected
        durations, and together they must finish the product. An entry that cannot is a YumiCellError
        naming `where` and the entry by its label (where it is in the file, which need not be in
        order of start)."""
        return EventSchedule(self._entries(self.replayed_options(planned, where)), 0)

    def replayed_options(self, planned: list[tuple[str, tuple[str, ...], float, str]], where: str,
                         tolerance: float = _TIME_RESOLUTION) -> list[Option]:
        """The options (panel, executors, the gstate each completes) of a schedule checked as
        `replay` checks it, in the order of their starts; a sub-action may start `tolerance` s before
        what it waits for ends (a schedule of durations rounded)."""
        state = self.initial
        clock = 0.0
        started: list[Option] = []
        for name, agents, start, label in sorted(planned, key=lambda e: e[2]):
            state, clock = self._run_until(state, clock, start, tolerance)
            match = [o for o in self.startable(state) if o.panel.name == name and set(o.group) == set(agents)]
            if not match:
                raise YumiCellError(f"{where}: {label} ({' + '.join(agents)} {name} at {start:g} s) "
                                    f"cannot start then: the workflow {self.graph.workflow.path} does not admit it "
                                    "after the entries before it, or its sub-agents are still busy")
            positions, running = state
            state = (positions, tuple(sorted((*running, (match[0], self.duration(match[0]))), key=_option_key)))
            started.append(match[0])
        state, clock = self._run_until(state, clock, float("inf"))
        if not self.is_final(state):
            raise YumiCellError(f"{where}: the schedule ends before the product is assembled")
        return started

    def _run_until(self, state: State, clock: float, until: float,
                   tolerance: float = _TIME_RESOLUTION) -> tuple[State, float]:
        """Let what runs end, up to time `until` (or until nothing runs); what ends within `tolerance`
        after it counts as ended by then."""
        while state[1] and clock + min(r for _, r in state[1]) <= until + tolerance:
            state, step = self.advance(state, ())
            clock += step
        if state[1] and clock < until != float("inf"):
            positions, running = state
            state = (positions, tuple((o, round(r - (until - clock), _TIME_DIGITS)) for o, r in running))
            clock = until
        elif not state[1] and until != float("inf"):
            clock = max(clock, until)
        return state, clock


def earliest_ends(after: list[tuple[int, ...]], durations: list[float]) -> list[float]:
    """When each of a list of sub-actions ends if it starts as soon as those it waits for (earlier
    in the list) have ended."""
    ends: list[float] = []
    for waits, duration in zip(after, durations):
        ends.append(max((ends[k] for k in waits), default=0.0) + duration)
    return ends


def _option_key(item: tuple[Option, float]) -> tuple[str, tuple[str, ...], int]:
    option, _ = item
    return option.panel.id, option.group, option.position
