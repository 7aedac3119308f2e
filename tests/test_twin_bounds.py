"""Resource bounds: big drawings compile in near-linear time, or are refused before any work."""

import re

import pytest

from scheduler.cli import main
from twin.drawing import LayeredShape, drawio_file
from twin.errors import WorkflowError
from twin.graph import build_graph, count_wips
from twin.mdp import compile_workflow
from twin.workflow import read_workflow

AGENTS = ("RobR", "RobL", "Op")


def chains(branches: int, panels: int) -> LayeredShape:
    """`branches` independent chains of `panels` panels, joined by one panel (or ending in one)."""
    n_panels = branches * panels + 1
    return LayeredShape(sub_agents=AGENTS, layers=((1,) * panels,) * branches,
                        tail=0 if branches > 1 else 1,
                        selections=tuple(frozenset({AGENTS[i % 2], "Op"}) for i in range(n_panels)))


def test_five_thousand_panel_chain_compiles(write_file):
    mdp = compile_workflow(write_file("chain.drawio", drawio_file(chains(1, 5_000).spec())))
    assert (mdp.n_states, mdp.n_state_action_pairs) == (5_002, 10_002)
    assert mdp.transitions.nbytes == 10_002 * 3 * 4  # no dense [states, actions] table is built


def test_five_thousand_loose_circles_find_their_panels(write_file):
    """Circles drawn over their panels, not as their children: found by geometry."""
    spec = drawio_file(chains(1, 1_666).spec(), circles_as_children=False)
    workflow = read_workflow(write_file("loose.drawio", spec))
    assert len(workflow.panels) == 1_667 and sum(len(p.selected) for p in workflow.panels) == 2 * 1_667
    assert compile_workflow(workflow.path).n_states == 1_668


def test_fourteen_branches_are_refused_at_once_naming_the_size(write_file, capsys):
    path = write_file("wide.drawio", drawio_file(chains(14, 2).spec()))
    assert count_wips(build_graph(read_workflow(path))) == 3 ** 14 + 1
    assert main(["compile", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err
    assert re.search(r"4,782,970 states .* more than the limit of 200,000; raise it with --max-states", err)


def test_max_states_option_sets_the_limit(write_file, capsys):
    path = write_file("two.drawio", drawio_file(chains(2, 2).spec()))  # 3 x 3 + 1 WIPs
    assert main(["compile", str(path), "--max-states", "10", "--json"]) == 0
    assert main(["compile", str(path), "--max-states", "9"]) == 2
    assert "10 states" in capsys.readouterr().err
    with pytest.raises(WorkflowError, match="more than the limit of 9"):
        compile_workflow(path, max_states=9)
