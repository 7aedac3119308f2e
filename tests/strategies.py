"""Hypothesis strategies for generated layered workflows, drawn to the draw.io convention.

A layered workflow has 1–3 independent branches, each a chain of layers; a layer is one panel or
alternative sequences (arms) whose last panels are joined by connectors (they lead to the same WIP).
Two or more branches meet in a join panel, followed by a short tail. Sub-agents are drawn from a
robot's two arms and humans. The defaults give single-panel alternatives in pairs; the bounds open
up longer, three-way and deeper-starting alternatives.
"""

from dataclasses import replace

from hypothesis import strategies as st

from twin.drawing import Arm, DrawingSpec, LayeredShape

AGENT_POOLS = (("RobR", "RobL", "Op"), ("Op1", "Op2"), ("RobR", "RobL", "Op1", "Op2"), ("Solo",))


@st.composite
def _layer(draw: st.DrawFn, depth: int, max_arms: int, max_arm_length: int,
           start_deeper: bool) -> tuple[Arm, ...]:
    """A layer at `depth` in its branch: its first arm is fed by the previous layer; with
    `start_deeper`, each other arm may be fed by an earlier layer or the branch's object."""
    n_arms = draw(st.sampled_from((1, 1, *range(2, max_arms + 1))))
    return tuple(Arm(length=draw(st.integers(1, max_arm_length)),
                     back=draw(st.integers(0, depth)) if a and start_deeper else 0)
                 for a in range(n_arms))


@st.composite
def layered_shapes(draw: st.DrawFn, max_branches: int = 3, max_layers: int = 3, max_tail: int = 2,
                   max_arms: int = 2, max_arm_length: int = 1, start_deeper: bool = False
                   ) -> LayeredShape:
    agents = draw(st.sampled_from(AGENT_POOLS))
    layers = tuple(
        tuple(draw(_layer(depth, max_arms, max_arm_length, start_deeper))
              for depth in range(draw(st.integers(1, max_layers))))
        for _ in range(draw(st.integers(1, max_branches))))
    tail = draw(st.integers(0 if len(layers) > 1 else 1, max_tail))
    unselected = LayeredShape(sub_agents=agents, layers=layers, tail=tail, selections=())
    selections = tuple(
        frozenset(draw(st.lists(st.sampled_from(agents), min_size=1, max_size=len(agents), unique=True)))
        for _ in unselected.panel_ids())
    return replace(unselected, selections=selections)


def layered_workflows(**bounds: int) -> st.SearchStrategy[DrawingSpec]:
    """Drawings of small layered workflows (see `layered_shapes` for the bounds)."""
    return layered_shapes(**bounds).map(LayeredShape.spec)
