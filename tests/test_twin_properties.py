"""Property tests on generated layered workflows: they compile into well-formed MDPs, equal to an
independent enumeration of the drawing read as a Petri net."""

import itertools
from collections import deque

import numpy as np
from hypothesis import HealthCheck, given, settings

from strategies import layered_shapes
from twin.drawing import DrawingSpec, LayeredShape, drawio_file
from twin.graph import build_graph, count_wips
from twin.mdp import WAIT, compile_workflow, robot_arms
from twin.workflow import read_workflow

RICH = dict(max_arms=3, max_arm_length=2, start_deeper=True)  # alternatives of every kind
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _compile(shape: LayeredShape, tmp_path, compressed: bool = False):
    path = tmp_path / "generated.drawio"
    path.write_text(drawio_file(shape.spec(), compressed=compressed))
    return compile_workflow(path)


def _reachable(successor: np.ndarray, start: int, backwards: bool = False) -> set[int]:
    """States reachable from `start` (with `backwards`: the states from which `start` is reached)."""
    neighbours: dict[int, set[int]] = {}
    for state, action in zip(*np.nonzero(successor >= 0)):
        a, b = int(state), int(successor[state, action])
        neighbours.setdefault(b if backwards else a, set()).add(a if backwards else b)
    seen, queue = {start}, deque([start])
    while queue:
        for nxt in neighbours.get(queue.popleft(), ()):
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return seen


@SETTINGS
@given(shape=layered_shapes(**RICH))
def test_every_state_is_reachable_and_reaches_the_finished_product(shape, tmp_path):
    mdp = _compile(shape, tmp_path)
    assert _reachable(mdp.successor, mdp.initial_state) == set(range(mdp.n_states))
    assert _reachable(mdp.successor, mdp.absorbing_state, backwards=True) == set(range(mdp.n_states))
    assert not mdp.admissible[mdp.absorbing_state].any()


@SETTINGS
@given(shape=layered_shapes(**RICH))
def test_states_are_the_product_of_branch_positions_plus_the_states_after_the_join(shape, tmp_path):
    mdp = _compile(shape, tmp_path)
    assert mdp.n_states == shape.expected_states()
    assert count_wips(build_graph(read_workflow(tmp_path / "generated.drawio"))) == mdp.n_states
    assert mdp.branches == len(shape.layers)


@SETTINGS
@given(shape=layered_shapes(**RICH))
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


def _petri_steps(spec: DrawingSpec) -> tuple[frozenset, frozenset, dict]:
    """The drawing read directly as a Petri net, with no code of the twin.

    A place per group of connected panels (they lead to one WIP) and per object; each panel is a
    transition from the places of its predecessor panels (or from its object when it has none) to
    its own group's place. A step fires transitions that take disjoint places with disjoint
    executors (a robot's selected arms together, every other sub-agent alone); a transition taking
    several places (a join) fires alone. Returns the initial and final markings and
    marking -> {action vector: next marking} for every reachable marking."""
    group = {p.id: frozenset({p.id}) for p in spec.panels}
    for a, b in spec.connectors:
        merged = group[a] | group[b]
        for pid in merged:
            group[pid] = merged
    objects = {oid for oid, *_ in spec.objects}
    transitions = []
    for panel in spec.panels:
        sources = [src for src, dst in spec.arrows if dst == panel.id]
        takes = frozenset(group[src] for src in sources if src in group) or frozenset(sources)
        arms = panel.selected & {"RobR", "RobL"}
        executors = [arms] * bool(arms) + [{agent} for agent in panel.selected - arms]
        transitions.append((panel.name, takes, group[panel.id], executors))
    initial = frozenset(objects)
    final = frozenset({group[spec.panels[-1].id]})
    steps: dict = {}
    queue = deque([initial])
    while queue:
        marking = queue.popleft()
        if marking in steps:
            continue
        enabled = [t for t in transitions if t[1] <= marking]
        moves = steps[marking] = {}
        for size in range(1, len(enabled) + 1):
            for chosen in itertools.combinations(enabled, size):
                taken = [place for t in chosen for place in t[1]]
                if len(taken) != len(set(taken)) or (size > 1 and any(len(t[1]) > 1 for t in chosen)):
                    continue
                after = (marking - set(taken)) | {t[2] for t in chosen}
                for doers in itertools.product(*(t[3] for t in chosen)):
                    if sum(map(len, doers)) != len(set().union(*doers)):
                        continue
                    vector = tuple(next((t[0] for t, d in zip(chosen, doers) if agent in d), WAIT)
                                   for agent in spec.sub_agents)
                    moves[vector] = after
                    queue.append(after)
    return initial, final, steps


@settings(SETTINGS, max_examples=80)
@given(shape=layered_shapes(**RICH))
def test_mdp_is_the_petri_net_of_the_drawing(shape, tmp_path):
    mdp = _compile(shape, tmp_path)
    initial, final, steps = _petri_steps(shape.spec())
    assert mdp.n_states == len(steps) == shape.expected_states()
    # The two transition graphs are the same up to the numbering of states (a bijection).
    state_of = {initial: mdp.initial_state}
    marking_of = {mdp.initial_state: initial}
    queue = deque([initial])
    while queue:
        marking = queue.popleft()
        state = state_of[marking]
        compiled = {mdp.action_vector(a): int(mdp.successor[state, a]) for a in mdp.admissible_actions(state)}
        assert set(compiled) == set(steps[marking]), mdp.state_labels[state]
        for vector, after in steps[marking].items():
            if after not in state_of:
                assert compiled[vector] not in marking_of
                state_of[after] = compiled[vector]
                marking_of[compiled[vector]] = after
                queue.append(after)
            assert state_of[after] == compiled[vector]
    assert state_of[final] == mdp.absorbing_state
