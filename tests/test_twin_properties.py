"""Property tests on generated layered workflows: they compile into well-formed MDPs."""

from collections import deque

import numpy as np
from hypothesis import HealthCheck, given, settings

from strategies import layered_shapes
from twin.drawing import LayeredShape, drawio_file
from twin.mdp import WAIT, compile_workflow, robot_arms

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _compile(shape: LayeredShape, tmp_path, compressed: bool = False):
    path = tmp_path / "generated.drawio"
    path.write_text(drawio_file(shape.spec(), compressed=compressed))
    return compile_workflow(path)


def _reachable(successor: np.ndarray, start: int) -> set[int]:
    seen, queue = {start}, deque([start])
    while queue:
        for nxt in successor[queue.popleft()]:
            if nxt >= 0 and nxt not in seen:
                seen.add(int(nxt))
                queue.append(int(nxt))
    return seen


@SETTINGS
@given(shape=layered_shapes())
def test_every_state_is_reachable_and_reaches_the_finished_product(shape, tmp_path):
    mdp = _compile(shape, tmp_path)
    assert _reachable(mdp.successor, mdp.initial_state) == set(range(mdp.n_states))
    for state in range(mdp.n_states):
        assert mdp.absorbing_state in _reachable(mdp.successor, state)
    assert not mdp.admissible[mdp.absorbing_state].any()


@SETTINGS
@given(shape=layered_shapes())
def test_states_are_the_product_of_branch_positions_plus_the_states_after_the_join(shape, tmp_path):
    mdp = _compile(shape, tmp_path)
    assert mdp.n_states == shape.expected_states()
    assert mdp.branches == len(shape.layers)


@SETTINGS
@given(shape=layered_shapes())
def test_actions_respect_branches_and_robots(shape, tmp_path):
    mdp = _compile(shape, tmp_path, compressed=True)
    arms = robot_arms(mdp.sub_agents)
    selected = {panel.name: panel.selected for panel in shape.spec().panels}
    assert mdp.action_table.shape == (mdp.n_actions, len(shape.sub_agents))
    for action in range(mdp.n_actions):
        vector = mdp.action_vector(action)
        active = [name for name in vector if name != WAIT]
        assert active, "the all-Wait action is never admissible"
        # One sub-action per independent branch: at most one sub-action from each branch starts.
        branches = [name.split("_")[0] for name in set(active)]
        assert len(branches) == len(set(branches))
        # A sub-action that selects both arms of the robot is executed by both together.
        for k, name in enumerate(vector):
            if name != WAIT and mdp.sub_agents[k] in arms:
                doers = {agent for agent, doing in zip(mdp.sub_agents, vector) if doing == name}
                assert doers <= selected[name]
                assert selected[name] & set(arms) <= doers
        if "Join" in active:
            assert set(active) == {"Join"}
