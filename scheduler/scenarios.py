"""The scenarios of thesis §5.2.2: restrictions of the compiled shaker MDP with n free actions.

n is defined here as the number of admissible state–action pairs the learner can still choose
between: the pairs of the states that are reachable from the initial state in the restricted MDP
and keep at least two actions (a state with one action is no choice). On the full compiled shaker
MDP this gives 327 (329 admissible pairs, two states with a single action); the thesis counts 326
("fully undefined, except for the choices that involve sub-actions executable only by the human").

A restriction with n free pairs is built from the policy-iteration optimum:
1. every state is pinned to its optimal action, so the optimal path stays available and no state
   is a dead end;
2. states are freed one at a time, closest to the initial state first (breadth-first in the
   restricted MDP, lowest state index on ties), starting from the optimal path's first state; a
   freed state keeps its optimal action and its next-best actions by optimal Q (lowest index on
   ties), as many as n still needs, never leaving exactly one pair to find;
3. freeing a state makes its successors reachable, each pinned until it is freed in turn.
Scenario 326 is the full MDP; scenarios 6 and 55 hit their n exactly.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

from scheduler.policy_iteration import Optimum
from twin.errors import YumiCellError
from twin.mdp import AssemblyMDP

FULL_MDP_SCENARIO = 326  # thesis §5.2.2.3: scheduling fully undefined
THESIS_SCENARIOS = (6, 55, FULL_MDP_SCENARIO)


@dataclass(frozen=True)
class Scenario:
    """A restricted MDP (the same states and actions; pinned pairs made inadmissible)."""

    thesis_n: int
    mdp: AssemblyMDP
    free_pairs: int


def _distances(mdp: AssemblyMDP, allowed: np.ndarray) -> np.ndarray:
    """Breadth-first hops from the initial state over the allowed pairs; -1 where unreachable."""
    distance = np.full(mdp.n_states, -1)
    distance[mdp.initial_state] = 0
    queue = deque([mdp.initial_state])
    while queue:
        state = queue.popleft()
        for nxt in mdp.successor[state, allowed[state]]:
            if distance[nxt] < 0:
                distance[nxt] = distance[state] + 1
                queue.append(int(nxt))
    return distance


def free_pair_count(mdp: AssemblyMDP) -> int:
    """n: admissible pairs of the reachable states that have at least two admissible actions."""
    counts = mdp.admissible.sum(axis=1)
    reachable = _distances(mdp, mdp.admissible) >= 0
    return int(counts[reachable & (counts >= 2)].sum())


def restrict(mdp: AssemblyMDP, optimum: Optimum, free_pairs: int) -> AssemblyMDP:
    """The restriction of `mdp` with exactly `free_pairs` free pairs around the optimal path."""
    policy, q_star = optimum.solution.policy, optimum.solution.q_values
    live = mdp.admissible.any(axis=1)
    allowed = np.zeros_like(mdp.admissible)
    allowed[np.flatnonzero(live), policy[live]] = True
    counts = mdp.admissible.sum(axis=1)
    considered = ~live | (counts < 2)
    total = 0
    while total < free_pairs:
        distance = _distances(mdp, allowed)
        candidates = np.flatnonzero((distance >= 0) & ~considered)
        if candidates.size == 0:
            break
        state = int(candidates[np.lexsort((candidates, distance[candidates]))[0]])
        considered[state] = True
        still_needed = free_pairs - total
        take = min(int(counts[state]), still_needed)
        if still_needed - take == 1:
            take -= 1
        if take < 2:
            continue
        # Optimal action first, then the next best by Q*; a stable sort keeps lower indices first.
        ranked = mdp.admissible_actions(state)[np.argsort(-q_star[state, mdp.admissible[state]],
                                                          kind="stable")]
        allowed[state, ranked[:take]] = True
        total += take
    restricted = mdp.restricted(allowed)
    if free_pair_count(restricted) != free_pairs:
        raise YumiCellError(f"{mdp.source}: no restriction with exactly {free_pairs} free "
                            f"state-action pairs (the full MDP has {free_pair_count(mdp)})")
    return restricted


def build_scenario(mdp: AssemblyMDP, optimum: Optimum, thesis_n: int) -> Scenario:
    """Scenario `thesis_n` of §5.2.2 on `mdp`: 326 is the full MDP, smaller n a restriction."""
    if thesis_n == FULL_MDP_SCENARIO:
        return Scenario(thesis_n=thesis_n, mdp=mdp, free_pairs=free_pair_count(mdp))
    restricted = restrict(mdp, optimum, thesis_n)
    return Scenario(thesis_n=thesis_n, mdp=restricted, free_pairs=free_pair_count(restricted))
