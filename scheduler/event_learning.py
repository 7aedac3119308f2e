"""Event-driven learning (issue 19, beyond the thesis): the model-based learner where a sub-action
starts as soon as a sub-agent is free and the workflow allows it (twin/events.py), not in
synchronous steps.

An episode is one product built to an event-driven schedule: the exact event-driven search
(EventTwin.optimal_schedule) on the learner's optimistic duration estimates (scheduler/model_based.py
DurationEstimates), executed in the twin (each sub-agent's duration drawn from the table, each
sub-action started once those it waits for have ended) or in the physics cell (the schedule's jobs
run by the cell's executor, as `play --dispatch event` runs them). Every executed sub-action's
duration updates the estimates; the next product's schedule is searched on them. The greedy
schedule (searched on the mean estimates) is scored by its expected cycle time under the table's
means, against the event-driven optimum.
"""

import numpy as np

from scheduler.episodes import LearningTrace
from scheduler.model_based import DurationEstimates
from twin.durations import RewardModel, human_agents, truncated_normal
from twin.events import EventSchedule, EventTwin
from twin.mdp import AssemblyMDP


def expected_dispatch_time(schedule: EventSchedule, mdp: AssemblyMDP, rewards: RewardModel) -> float:
    """The cycle of `schedule` (its order and who does what) when every sub-action lasts its mean."""
    means = {key: mean for key, (mean, _) in rewards.per_sub_action(mdp).items()}
    return schedule.dispatched_cycle_time([max(means[e.sub_action, a] for a in e.agents) for e in schedule.entries])


class EventEpisodes:
    """Products built one after the other to the event-driven schedule of the learner's estimates,
    in the twin (`run_in_cell` None) or by `run_in_cell(schedule, human_seconds)`, which returns each
    entry's sub-agents' executed durations, or None for an entry whose product was scrapped."""

    def __init__(self, mdp: AssemblyMDP, rewards: RewardModel, seed: int, estimates: DurationEstimates,
                 failure_cost: float, run_in_cell=None) -> None:
        self.mdp, self.rewards, self.estimates = mdp, rewards, estimates
        self.rng, self.failure_cost, self.run_in_cell = np.random.default_rng(seed), failure_cost, run_in_cell
        self._spread = rewards.per_sub_action(mdp)
        self._humans = set(human_agents(mdp))

    def schedule(self, durations: np.ndarray) -> EventSchedule:
        return EventTwin(self.mdp, self.estimates.as_rewards(durations)).optimal_schedule()

    def _drawn(self, schedule: EventSchedule) -> list[dict[str, float]]:
        return [{agent: float(truncated_normal(np.array([self._spread[e.sub_action, agent][0]]),
                                               np.array([self._spread[e.sub_action, agent][1]]), self.rng)[0])
                 for agent in e.agents} for e in schedule.entries]

    def run(self, episodes: int) -> LearningTrace:
        agents = self.mdp.sub_agents
        index = {name: k for k, name in enumerate(self.mdp.sub_actions)}
        totals, human_waits, robot_waits = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
        greedy = np.zeros(episodes + 1)
        greedy[0] = expected_dispatch_time(self.schedule(self.estimates.mean), self.mdp, self.rewards)
        for episode in range(episodes):
            schedule = self.schedule(self.estimates.optimistic())
            drawn = self._drawn(schedule)
            executed = drawn if self.run_in_cell is None else self.run_in_cell(schedule, drawn)
            done = [d for d in executed if d is not None]
            lengths = [max(d.values()) if d is not None else 0.0 for d in executed]
            cycle = schedule.dispatched_cycle_time(lengths)
            for entry, durations in zip(schedule.entries, executed):
                for agent, seconds in (durations or {}).items():
                    self.estimates.observe(agents.index(agent), index[entry.sub_action], seconds)
            scrapped = len(done) < len(executed)
            totals[episode] = -(cycle + (self.failure_cost if scrapped else 0.0))
            busy = {agent: sum(d.get(agent, 0.0) for d in done) for agent in agents}
            human_waits[episode] = sum(cycle - busy[a] for a in agents if a in self._humans)
            robot_waits[episode] = sum(cycle - busy[a] for a in agents if a not in self._humans)
            greedy[episode + 1] = expected_dispatch_time(self.schedule(self.estimates.mean), self.mdp, self.rewards)
        return LearningTrace(total_rewards=totals, human_waits=human_waits, robot_waits=robot_waits,
                             greedy_cycle_times=greedy, final_path=[])
