"""Hypothesis strategies for generated layered workflows, drawn to the draw.io convention.

A layered workflow has 1–3 independent branches, each a chain of layers; a layer is one panel or
two alternative panels joined by a connector (they lead to the same WIP). Two or more branches meet
in a join panel, followed by a short tail. Sub-agents are drawn from a robot's two arms and humans.
"""

from dataclasses import dataclass
from math import prod

from hypothesis import strategies as st

from drawio import PANEL_H, PANEL_W, DrawingSpec, PanelSpec

AGENT_POOLS = (("RobR", "RobL", "Op"), ("Op1", "Op2"), ("RobR", "RobL", "Op1", "Op2"), ("Solo",))


@dataclass(frozen=True)
class LayeredShape:
    """The shape of a generated workflow and the selections of its panels."""

    sub_agents: tuple[str, ...]
    layers: tuple[tuple[int, ...], ...]  # per branch, per layer: 1 panel or 2 alternatives
    tail: int
    selections: tuple[frozenset[str], ...]  # one per panel, in `panel_ids()` order

    @property
    def has_join(self) -> bool:
        return len(self.layers) > 1

    def panel_ids(self) -> list[str]:
        ids = [f"b{b}l{l}a{a}" for b, branch in enumerate(self.layers)
               for l, width in enumerate(branch) for a in range(width)]
        ids += ["join"] if self.has_join else []
        return ids + [f"tail{t}" for t in range(self.tail)]

    def expected_states(self) -> int:
        """Independent branches only: the product of per-branch positions, then the join and tail."""
        if not self.has_join:
            return len(self.layers[0]) + self.tail + 1
        return prod(len(branch) + 1 for branch in self.layers) + 1 + self.tail

    def spec(self) -> DrawingSpec:
        spec = DrawingSpec(sub_agents=self.sub_agents)
        selection = dict(zip(self.panel_ids(), self.selections))
        dx, dy = PANEL_W + 60, PANEL_H + 50
        last_of_branch: list[list[str]] = []
        for b, branch in enumerate(self.layers):
            spec.objects.append((f"piece{b}", f"Piece {b}", 20, 40 + dy * 2 * b))
            previous = [f"piece{b}"]
            for l, width in enumerate(branch):
                layer = [f"b{b}l{l}a{a}" for a in range(width)]
                for a, pid in enumerate(layer):
                    spec.panels.append(PanelSpec(pid, f"B{b}_Step{l}_{'AB'[a]}", set(selection[pid]),
                                                 160 + dx * l, 40 + dy * (2 * b + a)))
                    spec.arrows.extend((src, pid) for src in previous)
                if width == 2:
                    spec.connectors.append((layer[0], layer[1]))
                previous = layer
            last_of_branch.append(previous)
        column = 160 + dx * max(len(branch) for branch in self.layers)
        chain = [pid for pid in self.panel_ids() if pid == "join" or pid.startswith("tail")]
        previous = last_of_branch[0] if not self.has_join else [p for ps in last_of_branch for p in ps]
        for n, pid in enumerate(chain):
            name = "Join" if pid == "join" else f"Tail_{pid[4:]}"
            spec.panels.append(PanelSpec(pid, name, set(selection[pid]), column + dx * n, 40))
            spec.arrows.extend((src, pid) for src in previous)
            previous = [pid]
        return spec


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
