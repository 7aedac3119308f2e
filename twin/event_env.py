"""The event-driven twin as an environment (issue 19, beyond the thesis): a semi-MDP over the model
of twin/events.py, where a decision is taken at the start and whenever a sub-action ends (a
sub-agent becomes free, a branch or a join may start), not in the synchronous steps of §4.4.

The observation is the WIP (each branch's completed position) and what runs, with how long it has
run; an action is a set of sub-actions to start now (one of `decisions()`: disjoint sub-agents and
branches, the empty set only while something runs). A step starts them and runs until the next
sub-action ends; its reward is minus the time that took, so an episode's return is minus the
product's cycle time, and `ended` gives each ended sub-action's duration per sub-agent. Sub-actions
last what is drawn for them when they start (each sub-agent from its Gaussian, truncated at zero; a
bimanual one as long as its slower arm); the physics cell (cell/env.py) runs them instead.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import dm_env
import numpy as np

from twin.durations import RewardModel, truncated_normal
from twin.errors import InadmissibleActionError
from twin.events import EventTwin, State
from twin.mdp import AssemblyMDP, Option

# Two sub-actions ending this close together (s) end in one event: the search's time resolution.
SAME_EVENT_S = 1e-9


@dataclass(frozen=True)
class EventObservation:
    """What a decision sees: each branch's completed position (the WIP), the sub-actions running
    with the seconds each has run, and the seconds since the product began."""

    positions: tuple[tuple[int, int], ...]
    running: tuple[tuple[Option, float], ...]
    time: float


@dataclass(frozen=True)
class Ended:
    """A sub-action that ended in a step: its executors' durations, and whether it ended well."""

    option: Option
    durations: dict[str, float]
    ok: bool = True


def decision_label(decision: tuple[Option, ...]) -> str:
    return " + ".join(f"{'+'.join(o.group)} {o.panel.name}" for o in decision) or "wait"


class EventEnvironment(ABC):
    """What the twin's and the cell's event-driven environments share: the WIP, what runs since
    when, the clock, the admissible decisions and the time steps. A subclass starts sub-actions
    (`_start`) and runs until the next one ends (`_run_to_next_end`)."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, seed: int, failure_cost: float = 0.0) -> None:
        self.mdp, self.failure_cost = mdp, failure_cost
        self.twin = EventTwin(mdp, rewards)
        self.rng = np.random.default_rng(seed)
        self._spread = rewards.per_sub_action(mdp)
        self.ended: list[Ended] = []
        self._positions: dict[int, int] | None = None
        self._since: dict[Option, float] = {}  # running sub-action → when it started
        self.clock = 0.0
        self.over = False  # the product is finished or scrapped

    def reset(self) -> dm_env.TimeStep:
        self._positions = dict(self.twin.initial[0])
        self._since, self.clock, self.ended, self.over = {}, 0.0, [], False
        self._begin()
        return dm_env.restart(self.observation())

    def observation(self) -> EventObservation:
        if self._positions is None:
            raise InadmissibleActionError("the episode has not started: call reset() first")
        return EventObservation(tuple(sorted(self._positions.items())),
                                tuple((o, self.clock - start) for o, start in self._since.items()), self.clock)

    def decisions(self) -> list[tuple[Option, ...]]:
        """The sets of sub-actions that may start now."""
        return list(self.twin.decisions(self._state()))

    def _state(self) -> State:
        # The remaining times do not decide what may start: what runs is given with its elapsed time.
        observation = self.observation()
        return observation.positions, observation.running

    def step(self, decision: tuple[Option, ...]) -> dm_env.TimeStep:
        if self.over:
            return self.reset()  # dm_env: a step after the LAST time step starts the next episode
        if decision not in self.decisions():
            raise InadmissibleActionError(f"{decision_label(decision)} may not start at {self.clock:.3f} s in "
                                          f"WIP {self.observation().positions}")
        for option in decision:
            self._since[option] = self.clock
        self._start(decision)
        self.ended, elapsed = self._run_to_next_end()
        self.clock += elapsed
        failed = not all(e.ok for e in self.ended)
        for ended in self.ended:
            del self._since[ended.option]
            if ended.ok:
                self._positions = ended.option.apply(self._positions)
        if failed:
            self._scrap()
            self.over = True
            return dm_env.termination(-(elapsed + self.failure_cost), self.observation())
        if self.twin.is_final(self._state()):
            self.over = True
            return dm_env.termination(-elapsed, self.observation())
        return dm_env.transition(-elapsed, self.observation())

    def draw(self, option: Option, agents: tuple[str, ...]) -> dict[str, float]:
        """A duration of `option` for each of `agents`, from its Gaussian truncated at zero."""
        spread = [self._spread[option.panel.name, agent] for agent in agents]
        drawn = truncated_normal(np.array([m for m, _ in spread]), np.array([s for _, s in spread]), self.rng)
        return {agent: float(seconds) for agent, seconds in zip(agents, drawn)}

    @abstractmethod
    def _begin(self) -> None:
        """A product begins."""

    @abstractmethod
    def _start(self, decision: tuple[Option, ...]) -> None:
        """Start the sub-actions of `decision` now."""

    @abstractmethod
    def _run_to_next_end(self) -> tuple[list[Ended], float]:
        """Run until a sub-action ends: those that ended then, and the seconds that took."""

    def _scrap(self) -> None:
        """A sub-action failed: where a cell can fail, it clears the product away (the twin's never do)."""


class EventTwinEnv(EventEnvironment):
    """Episodes of the event-driven twin: durations drawn from the table's Gaussians."""

    def _begin(self) -> None:
        self._ends: dict[Option, tuple[float, dict[str, float]]] = {}

    def _start(self, decision: tuple[Option, ...]) -> None:
        for option in decision:
            durations = self.draw(option, option.group)
            self._ends[option] = (self.clock + max(durations.values()), durations)

    def _run_to_next_end(self) -> tuple[list[Ended], float]:
        next_end = min(end for end, _ in self._ends.values())
        ended = [Ended(option, durations) for option, (end, durations) in self._ends.items()
                 if end - next_end <= SAME_EVENT_S]
        for e in ended:
            del self._ends[e.option]
        return ended, next_end - self.clock
