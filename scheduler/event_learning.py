"""Event-driven learning (issue 19, beyond the thesis): the model-based learner in the semi-MDP of
twin/event_env.py, deciding at the start and whenever a sub-action ends what to start next.

At each decision it plans with the exact event-driven search (EventTwin.best_decision) from the
state it is in, on its optimistic duration estimates (scheduler/model_based.py DurationEstimates):
what runs is expected to end when its estimate is up, so a sub-action that overruns its estimate is
waited for, and the rest of the product is rescheduled around it. Every ended sub-action's duration
updates the estimates at once, within the product too. In the twin the durations are drawn from the
table; in the physics cell (cell/env.py CellEventEnv) the arms run them.

The greedy schedule after an episode (the exact search from the start on the mean estimates) is
scored by its expected cycle time under the table's means, against the event-driven optimum.
"""

import numpy as np

from scheduler.episodes import LearningTrace
from scheduler.model_based import DurationEstimates
from twin.durations import RewardModel, human_agents
from twin.event_env import EventEnvironment, EventObservation
from twin.events import EventSchedule, EventTwin
from twin.mdp import AssemblyMDP, Option


def expected_dispatch_time(schedule: EventSchedule, mdp: AssemblyMDP, rewards: RewardModel) -> float:
    """The cycle of `schedule` (its order and who does what) when every sub-action lasts its mean."""
    means = {key: mean for key, (mean, _) in rewards.per_sub_action(mdp).items()}
    return schedule.dispatched_cycle_time([max(means[e.sub_action, a] for a in e.agents) for e in schedule.entries])


class EventLearner:
    """Duration estimates, and the decision of the exact event-driven search on their optimistic bounds."""

    def __init__(self, mdp: AssemblyMDP, estimates: DurationEstimates) -> None:
        self.mdp, self.estimates = mdp, estimates
        self._index = {name: k for k, name in enumerate(mdp.sub_actions)}

    def act(self, observation: EventObservation) -> tuple[Option, ...]:
        twin = EventTwin(self.mdp, self.estimates.as_rewards(self.estimates.optimistic()))
        return twin.best_decision(twin.state_after(observation.positions, observation.running))

    def observe(self, option: Option, durations: dict[str, float]) -> None:
        for agent, seconds in durations.items():
            self.estimates.observe(self.mdp.sub_agents.index(agent), self._index[option.panel.name], seconds)

    def greedy_schedule(self) -> EventSchedule:
        return EventTwin(self.mdp, self.estimates.as_rewards(self.estimates.mean)).optimal_schedule()


def run_event_episodes(learner: EventLearner, env: EventEnvironment, rewards: RewardModel,
                       episodes: int) -> LearningTrace:
    """`episodes` products, each decided event by event; the waits are each sub-agent's part of the
    product's time without a sub-action that ended well."""
    mdp = learner.mdp
    humans = set(human_agents(mdp))
    totals, human_waits, robot_waits = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    greedy = np.zeros(episodes + 1)
    greedy[0] = expected_dispatch_time(learner.greedy_schedule(), mdp, rewards)
    for episode in range(episodes):
        timestep = env.reset()
        busy = dict.fromkeys(mdp.sub_agents, 0.0)
        while not timestep.last():
            timestep = env.step(learner.act(timestep.observation))
            totals[episode] += timestep.reward
            for ended in env.ended:
                learner.observe(ended.option, ended.durations)
                if ended.ok:
                    for agent, seconds in ended.durations.items():
                        busy[agent] += seconds
        cycle = env.clock
        human_waits[episode] = sum(cycle - busy[a] for a in mdp.sub_agents if a in humans)
        robot_waits[episode] = sum(cycle - busy[a] for a in mdp.sub_agents if a not in humans)
        greedy[episode + 1] = expected_dispatch_time(learner.greedy_schedule(), mdp, rewards)
    return LearningTrace(total_rewards=totals, human_waits=human_waits, robot_waits=robot_waits,
                         greedy_cycle_times=greedy, final_path=[])
