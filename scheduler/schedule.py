"""Greedy paths and the schedules they spell out (thesis algorithm 1 row 21, algorithm 2 row 40).

One greedy-path function serves every learner and policy iteration: from the initial state, take
the action of highest Q among the admissible ones (`q` is -inf elsewhere), the lowest index on
ties, until the absorbing state.
"""

import numpy as np

from twin.durations import RewardModel
from twin.events import EventSchedule
from twin.mdp import AssemblyMDP


def greedy_path(mdp: AssemblyMDP, q: np.ndarray) -> list[int]:
    """The actions of the greedy path w.r.t. `q` [S, A] from the initial to the absorbing state."""
    actions: list[int] = []
    state = mdp.initial_state
    successor = mdp.successor
    # The WIP only grows along a path (the compiled MDP is acyclic), so n_states steps suffice.
    for _ in range(mdp.n_states):
        if state == mdp.absorbing_state:
            return actions
        action = int(np.argmax(q[state]))
        actions.append(action)
        state = int(successor[state, action])
    raise ValueError(f"greedy path of {mdp.source} does not reach the absorbing state")


def expected_cycle_time(path: list[int], rewards: RewardModel) -> float:
    """Expected duration of a path: the sum of its actions' expected durations (thesis §5.2.3)."""
    return float(rewards.expected_duration[path].sum())


def schedule_steps(mdp: AssemblyMDP, path: list[int]) -> list[dict[str, str]]:
    """One mapping sub-agent → sub-action per step (thesis table 5.9); `Wait` for an idle one."""
    return [dict(zip(mdp.sub_agents, mdp.action_vector(action))) for action in path]


def table(header: list[str], rows: list[list[str]], numbers: tuple[int, ...] = ()) -> str:
    """Columns padded to their widest cell; the `numbers` columns right-aligned."""
    widths = [max(len(row[col]) for row in [header, *rows]) for col in range(len(header))]
    lines = ["  ".join(cell.rjust(width) if col in numbers else cell.ljust(width)
                       for col, (cell, width) in enumerate(zip(row, widths))).rstrip()
             for row in [header, *rows]]
    return "\n".join(lines)


def format_schedule(mdp: AssemblyMDP, path: list[int], rewards: RewardModel) -> str:
    """The schedule as a text table in the layout of thesis table 5.9, with each step's duration."""
    return table(["Order", *mdp.sub_agents, "Expected [s]"],
                  [[f"{step}", *mdp.action_vector(action), f"{rewards.expected_duration[action]:.4f}"]
                   for step, action in enumerate(path, start=1)])


def format_event_schedule(agents: tuple[str, ...], schedule: EventSchedule) -> str:
    """An event-driven schedule as a Gantt-like table: each sub-agent's sub-actions in turn, with
    their start and end at the expected durations (a bimanual one under both arms)."""
    rows = [[agent, entry.sub_action, f"{entry.start:.4f}", f"{entry.end:.4f}",
             " + ".join(a for a in entry.agents if a != agent)]
            for agent in agents for entry in schedule.entries if agent in entry.agents]
    return table(["Sub-agent", "Sub-action", "Start [s]", "End [s]", "Together with"], rows, numbers=(2, 3))
