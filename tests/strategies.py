"""Hypothesis strategies for generated layered workflows, drawn to the draw.io convention.

A layered workflow has 1–3 independent branches, each a chain of layers; a layer is one panel or
two alternative panels joined by a connector (they lead to the same WIP). Two or more branches meet
in a join panel, followed by a short tail. Sub-agents are drawn from a robot's two arms and humans.
"""

from hypothesis import strategies as st

from twin.drawing import DrawingSpec, LayeredShape

AGENT_POOLS = (("RobR", "RobL", "Op"), ("Op1", "Op2"), ("RobR", "RobL", "Op1", "Op2"), ("Solo",))


@st.composite
def layered_shapes(draw: st.DrawFn, max_branches: int = 3, max_layers: int = 3,
                   max_tail: int = 2) -> LayeredShape:
    agents = draw(st.sampled_from(AGENT_POOLS))
    layers = tuple(
        tuple(draw(st.lists(st.sampled_from((1, 1, 2)), min_size=1, max_size=max_layers)))
        for _ in range(draw(st.integers(1, max_branches))))
    tail = draw(st.integers(0 if len(layers) > 1 else 1, max_tail))
    n_panels = sum(sum(branch) for branch in layers) + (len(layers) > 1) + tail
    selections = tuple(
        frozenset(draw(st.lists(st.sampled_from(agents), min_size=1, max_size=len(agents), unique=True)))
        for _ in range(n_panels))
    return LayeredShape(sub_agents=agents, layers=layers, tail=tail, selections=selections)


def layered_workflows(**bounds: int) -> st.SearchStrategy[DrawingSpec]:
    """Drawings of small layered workflows (see `layered_shapes` for the bounds)."""
    return layered_shapes(**bounds).map(LayeredShape.spec)
