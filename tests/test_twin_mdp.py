"""The compiled shaker MDP (thesis §4.4 and figure 4.7) and the rules of its actions."""

from functools import lru_cache

import pytest

from conftest import SHAKER, TABLE_5_9, THESIS_DURATIONS
from twin.durations import read_durations, reward_model
from twin.drawing import DrawingSpec, PanelSpec, drawio_file
from twin.errors import WorkflowError
from twin.mdp import WAIT, compile_workflow


@pytest.fixture(scope="module")
def shaker():
    return compile_workflow(SHAKER)


def vectors_of(mdp, state):
    return {mdp.action_vector(a) for a in mdp.admissible_actions(state)}


def test_shaker_counts(shaker):
    assert shaker.sub_agents == ("YuMiR", "YuMiL", "Human")
    assert (shaker.n_states, shaker.n_actions, shaker.n_state_action_pairs) == (58, 82, 329)
    assert shaker.branches == 2
    assert not shaker.admissible[shaker.absorbing_state].any()


def test_initial_state_choices(shaker):
    first = vectors_of(shaker, shaker.initial_state)
    # The upper part starts with Place_C1, the lower with Place_Glass or Manual_ready (thesis 6.5a).
    assert ("Place_C1", "Wait", "Place_Glass") in first
    assert ("Place_C1", "Wait", "Manual_ready") in first
    assert ("Manual_ready", "Wait", "Place_C1") in first
    assert ("Wait", "Wait", "Place_Glass") in first
    assert all("Press_Leash" not in v and "Place_C2" not in v for v in first)
    # One sub-action per independent branch: glass and manual are both lower-part work.
    assert ("Manual_ready", "Wait", "Place_Glass") not in first


def test_table_5_9_schedule_is_a_path_of_the_mdp(shaker):
    index = {shaker.action_vector(a): a for a in range(shaker.n_actions)}
    state = shaker.initial_state
    for vector in TABLE_5_9:
        state = shaker.successor[state, index[vector]]
        assert state >= 0, vector
    assert state == shaker.absorbing_state


def test_action_rules(shaker):
    for action in range(shaker.n_actions):
        right, left, human = shaker.action_vector(action)
        for bimanual in ("Press_VortexFilter", "Screw_C1"):
            assert (right == bimanual) == (left == bimanual), (right, left)
        if "Screw_C2" in (right, left, human):
            assert (right, left) == (WAIT, WAIT)  # the joining panel goes alone
    assert {shaker.action_vector(a) for a in shaker.admissible_actions(shaker.absorbing_state - 1)} \
        <= {(WAIT, "Place_inBox", WAIT), (WAIT, WAIT, "Place_inBox")}


def test_place_in_box_is_the_last_step(shaker):
    last = [s for s in range(shaker.n_states) if shaker.absorbing_state in shaker.successor[s]]
    assert len(last) == 1
    assert vectors_of(shaker, last[0]) == {(WAIT, "Place_inBox", WAIT), (WAIT, WAIT, "Place_inBox")}


def _chain_spec(**extra) -> DrawingSpec:
    spec = DrawingSpec(sub_agents=("ArmR", "ArmL", "Op"))
    spec.objects.append(("o", "Piece", 0, 0))
    spec.panels += [PanelSpec("a", "A", {"Op"}, 200, 0), PanelSpec("b", "B", {"Op"}, 400, 0),
                    PanelSpec("c", "C", {"Op"}, 400, 150), PanelSpec("d", "D", {"Op"}, 600, 0)]
    spec.arrows += [("o", "a"), ("a", "b"), ("a", "c"), ("b", "d"), ("c", "d")]
    for key, value in extra.items():
        setattr(spec, key, value)
    return spec


def test_join_of_branches_that_share_a_panel_is_refused(write_file):
    path = write_file("shared.drawio", drawio_file(_chain_spec()))
    with pytest.raises(WorkflowError, match=r"panel 'D' \(cell d\): joins branches that are not independent"):
        compile_workflow(path)


def test_connected_alternatives_are_fine(write_file):
    path = write_file("alt.drawio", drawio_file(_chain_spec(connectors=[("b", "c")])))
    mdp = compile_workflow(path)
    assert mdp.n_states == 4 and mdp.branches == 1


def test_two_final_panels_are_refused(write_file):
    spec = _chain_spec(connectors=[("b", "c")])
    spec.panels.append(PanelSpec("e", "E", {"Op"}, 600, 150))
    spec.arrows.append(("c", "e"))
    with pytest.raises(WorkflowError, match=r"one final panel, found 2"):
        compile_workflow(write_file("two.drawio", drawio_file(spec)))


def test_same_action_to_two_wips_is_refused(write_file):
    spec = _chain_spec()
    spec.panels = [PanelSpec("a", "A", {"Op"}, 200, 0), PanelSpec("b", "B", {"Op"}, 400, 0),
                   PanelSpec("c", "B", {"Op"}, 400, 150), PanelSpec("e", "E", {"Op"}, 600, 150),
                   PanelSpec("d", "D", {"Op"}, 800, 0)]
    spec.arrows = [("o", "a"), ("a", "b"), ("a", "c"), ("c", "e"), ("b", "d"), ("e", "d")]
    spec.connectors = [("b", "e")]
    with pytest.raises(WorkflowError, match=r"action \[Wait, Wait, B\] from WIP \(A\) leads to two different WIPs"):
        compile_workflow(write_file("dup.drawio", drawio_file(spec)))


def test_table_5_9_is_the_unique_shortest_path_of_the_shaker(shaker):
    """Exhaustive search over every path at the table 5.1 means (independent of any learner)."""
    duration = reward_model(shaker, read_durations(THESIS_DURATIONS)).expected_duration

    @lru_cache(maxsize=None)
    def shortest(state: int) -> tuple[float, int, int]:
        """(shortest time to finish, how many paths achieve it, how many paths there are)."""
        if state == shaker.absorbing_state:
            return 0.0, 1, 1
        options = [(duration[a] + shortest(int(shaker.successor[state, a]))[0],
                    *shortest(int(shaker.successor[state, a]))[1:]) for a in shaker.admissible_actions(state)]
        best = min(time for time, _, _ in options)
        return (best, sum(n for time, n, _ in options if time - best < 1e-9),
                sum(total for _, _, total in options))

    best, optimal_paths, all_paths = shortest(shaker.initial_state)
    assert best == pytest.approx(43.57, abs=1e-9)
    assert optimal_paths == 1 and all_paths == 1_746_888


def test_alternative_fed_only_by_objects_is_offered_from_the_start(write_file):
    """objects -> Insert_Pin -> Press_Pin, objects -> Insert_Press_Pin, Press_Pin ⇢ Insert_Press_Pin:
    the one-step alternative starts where the two-step one does, from the null WIP."""
    spec = DrawingSpec(sub_agents=("ArmR", "ArmL", "Op"))
    spec.objects.append(("pin", "Pin", 0, 0))
    spec.panels += [PanelSpec("i", "Insert_Pin", {"Op"}, 200, 0),
                    PanelSpec("p", "Press_Pin", {"ArmR", "ArmL"}, 400, 0),
                    PanelSpec("ip", "Insert_Press_Pin", {"ArmR", "ArmL"}, 300, 150),
                    PanelSpec("f", "Final", {"Op"}, 600, 0)]
    spec.arrows += [("pin", "i"), ("i", "p"), ("pin", "ip"), ("p", "f"), ("ip", "f")]
    spec.connectors.append(("p", "ip"))
    mdp = compile_workflow(write_file("pin.drawio", drawio_file(spec)))
    start = vectors_of(mdp, mdp.initial_state)
    assert start == {(WAIT, WAIT, "Insert_Pin"), ("Insert_Press_Pin", "Insert_Press_Pin", WAIT)}
    index = {mdp.action_vector(a): a for a in range(mdp.n_actions)}
    one_step = mdp.successor[mdp.initial_state, index[("Insert_Press_Pin", "Insert_Press_Pin", WAIT)]]
    inserted = mdp.successor[mdp.initial_state, index[(WAIT, WAIT, "Insert_Pin")]]
    assert mdp.successor[inserted, index[("Press_Pin", "Press_Pin", WAIT)]] == one_step  # one WIP
    assert mdp.n_states == 4
