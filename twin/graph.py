"""The graph of gstates (thesis §6.2 step 2, algorithms 3–6), built directly rather than recursively.

A gstate stands for one action panel, or for several panels joined by connectors (they lead to the
same WIP). Object gstates are the null position of each independent branch. Two parallelisms are
told apart (thesis §6.2): a joined gstate ends *alternative* branches; a single panel reached from
several gstates *joins independent* branches, which must share no panel.
"""

from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field
from math import prod

from twin.errors import WorkflowError
from twin.workflow import Panel, Workflow


@dataclass(frozen=True)
class GState:
    """A node of the graph: its generator panels and the gstates each panel is reached from."""

    id: int
    panels: tuple[Panel, ...]
    # panel id -> gstates whose completion that panel needs; empty for a leaf panel.
    panel_inputs: dict[str, tuple[int, ...]] = field(hash=False)
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    is_join: bool
    branch: int

    @property
    def is_object(self) -> bool:
        return not self.panels

    @property
    def name(self) -> str:
        return "|".join(p.name for p in self.panels) if self.panels else "start"


@dataclass(frozen=True)
class Branch:
    """A run of gstates between joins; leaf branches start at an object gstate (`start`)."""

    id: int
    gstates: tuple[int, ...]
    start: int | None
    joins_into: int | None


@dataclass(frozen=True)
class WorkflowGraph:
    """Gstates (object gstates included), the branches they form and the final gstate."""

    workflow: Workflow
    gstates: tuple[GState, ...]
    branches: tuple[Branch, ...]
    root: int

    @property
    def leaf_branches(self) -> tuple[Branch, ...]:
        """The independent branches that hold a position in the initial (null) WIP."""
        return tuple(b for b in self.branches if b.start is not None)


class _UnionFind:
    """Disjoint sets over hashable items (panel ids, gstate ids)."""

    def __init__(self, items: Iterable[Hashable]) -> None:
        self.parent: dict[Hashable, Hashable] = {item: item for item in items}

    def find(self, item: Hashable) -> Hashable:
        while self.parent[item] != item:
            self.parent[item] = self.parent[self.parent[item]]
            item = self.parent[item]
        return item

    def union(self, a: Hashable, b: Hashable) -> None:
        self.parent[self.find(a)] = self.find(b)


def _check_edges(workflow: Workflow) -> None:
    path = workflow.path
    panel_ids = {p.id for p in workflow.panels}
    object_ids = {o.id for o in workflow.objects}
    for arrow in workflow.arrows:
        if arrow.target in object_ids:
            raise WorkflowError(path, f"an object has only outgoing arrows, but arrow {arrow.id} "
                                      "enters it", workflow.element(arrow.target))
        if arrow.source == arrow.target:
            raise WorkflowError(path, "arrow from a panel to itself", f"arrow {arrow.id}")
    for connector in workflow.connectors:
        if connector.source == connector.target:
            raise WorkflowError(path, "connector from a panel to itself", f"connector {connector.id}")
        for end in (connector.source, connector.target):
            if end not in panel_ids:
                raise WorkflowError(path, f"connector {connector.id} must link two panels, but "
                                          "one end is not a panel", workflow.element(end))


def _check_acyclic(workflow: Workflow, successors: dict[str, list[str]]) -> None:
    state = {pid: 0 for pid in successors}  # 0 unseen, 1 on the stack, 2 done
    for start in successors:
        if state[start]:
            continue
        stack: list[tuple[str, int]] = [(start, 0)]
        trail = [start]
        state[start] = 1
        while stack:
            node, index = stack[-1]
            if index < len(successors[node]):
                stack[-1] = (node, index + 1)
                nxt = successors[node][index]
                if state[nxt] == 1:
                    loop = trail[trail.index(nxt):] + [nxt]
                    names = " -> ".join(workflow.element(pid) for pid in loop)
                    raise WorkflowError(workflow.path, f"arrows form a cycle: {names}")
                if state[nxt] == 0:
                    state[nxt] = 1
                    stack.append((nxt, 0))
                    trail.append(nxt)
            else:
                state[node] = 2
                stack.pop()
                trail.pop()


def _check_fed_by_objects(workflow: Workflow, successors: dict[str, list[str]]) -> None:
    reached: set[str] = set()
    object_ids = {o.id for o in workflow.objects}
    frontier = [a.target for a in workflow.arrows if a.source in object_ids]
    while frontier:
        pid = frontier.pop()
        if pid not in reached:
            reached.add(pid)
            frontier.extend(successors[pid])
    for panel in workflow.panels:
        if panel.id not in reached:
            raise WorkflowError(workflow.path, "no object leads to this panel (draw an arrow from "
                                               "the piece it starts from)", workflow.element(panel.id))


def build_graph(workflow: Workflow) -> WorkflowGraph:
    """Build the gstates of a workflow and check that its branches are well formed."""
    path = workflow.path
    _check_edges(workflow)
    panel_ids = [p.id for p in workflow.panels]
    panel_id_set = set(panel_ids)
    panel_arrows = [a for a in workflow.arrows if a.source in panel_id_set]
    successors: dict[str, list[str]] = {pid: [] for pid in panel_ids}
    predecessors: dict[str, list[str]] = {pid: [] for pid in panel_ids}
    for arrow in panel_arrows:
        successors[arrow.source].append(arrow.target)
        predecessors[arrow.target].append(arrow.source)
    _check_acyclic(workflow, successors)
    _check_fed_by_objects(workflow, successors)

    # Connected panels lead to the same WIP: one gstate each group (thesis Join_gstates).
    connected = _UnionFind(panel_ids)
    for connector in workflow.connectors:
        connected.union(connector.source, connector.target)
    groups: dict[str, list[Panel]] = {}
    for panel in workflow.panels:
        groups.setdefault(connected.find(panel.id), []).append(panel)
    gstate_of: dict[str, int] = {}
    group_panels = list(groups.values())
    for gid, panels in enumerate(group_panels):
        for panel in panels:
            gstate_of[panel.id] = gid

    panel_inputs: list[dict[str, tuple[int, ...]]] = []
    for gid, panels in enumerate(group_panels):
        entry = {}
        for panel in panels:
            sources = sorted({gstate_of[source] for source in predecessors[panel.id]})
            if gid in sources:
                raise WorkflowError(path, "arrow between two panels that a connector joins into one "
                                          "WIP", workflow.element(panel.id))
            entry[panel.id] = tuple(sources)
        panel_inputs.append(entry)
    inputs = [sorted({g for srcs in entry.values() for g in srcs}) for entry in panel_inputs]
    outputs: list[list[int]] = [[] for _ in group_panels]
    for gid, ins in enumerate(inputs):
        for src in ins:
            outputs[src].append(gid)

    is_join = []
    for gid, panels in enumerate(group_panels):
        multi = [p for p in panels if len(panel_inputs[gid][p.id]) > 1]
        if multi and len(panels) > 1:
            raise WorkflowError(path, "a panel that joins independent branches cannot also be "
                                      "connected to alternative panels", workflow.element(multi[0].id))
        is_join.append(bool(multi))

    roots = [gid for gid in range(len(group_panels)) if not outputs[gid]]
    if len(roots) != 1:
        names = ", ".join(workflow.element(group_panels[g][0].id) for g in roots)
        raise WorkflowError(path, f"the workflow must end in one final panel, found {len(roots)}: "
                                  f"{names}")

    # Branches: gstates linked other than through a join's incoming arrows.
    same_branch = _UnionFind(range(len(group_panels)))
    for gid, ins in enumerate(inputs):
        if not is_join[gid]:
            for src in ins:
                same_branch.union(gid, src)
    branch_key = [same_branch.find(g) for g in range(len(group_panels))]
    for gid, ins in enumerate(inputs):
        if is_join[gid]:
            seen: dict[int, int] = {}
            for src in ins:
                key = branch_key[src]
                if key == branch_key[gid] or key in seen:
                    other = seen.get(key, gid)
                    raise WorkflowError(
                        path, f"joins branches that are not independent: "
                              f"{workflow.element(group_panels[src][0].id)} and "
                              f"{workflow.element(group_panels[other][0].id)} share earlier panels",
                        workflow.element(group_panels[gid][0].id))
                seen[key] = src

    keys = list(dict.fromkeys(branch_key))  # in the order of their first gstate
    branch_index = {key: index for index, key in enumerate(keys)}
    members: list[list[int]] = [[] for _ in keys]
    for gid in range(len(group_panels)):
        members[branch_index[branch_key[gid]]].append(gid)

    gstates: list[GState] = []
    branches: list[Branch] = []
    next_id = len(group_panels)
    object_outputs: dict[int, list[int]] = {}
    for bid, gids in enumerate(members):
        # A gstate is a leaf when one of its panels needs no earlier gstate: alternatives joined by
        # a connector may start at different depths, one of them from the objects.
        leaves = [g for g in gids if not all(panel_inputs[g].values())]
        entered_by_join = [g for g in gids if is_join[g]]
        if leaves and entered_by_join:
            raise WorkflowError(path, "a branch cannot both start from objects and continue a join "
                                      f"({workflow.element(group_panels[leaves[0]][0].id)})",
                                workflow.element(group_panels[entered_by_join[0]][0].id))
        start = None
        if leaves:
            start = next_id
            next_id += 1
            object_outputs[start] = leaves
        top = [g for g in gids if any(branch_key[o] != branch_key[g] for o in outputs[g])]
        joins_into = branch_index[branch_key[outputs[top[0]][0]]] if top else None
        branches.append(Branch(id=bid, gstates=tuple(gids), start=start, joins_into=joins_into))

    branch_of = {g: branch_index[branch_key[g]] for g in range(len(group_panels))}
    start_of_leaf = {leaf: b.start for b in branches if b.start is not None
                     for leaf in object_outputs[b.start]}
    for gid, panels in enumerate(group_panels):
        ins = tuple(inputs[gid]) + ((start_of_leaf[gid],) if gid in start_of_leaf else ())
        gstates.append(GState(id=gid, panels=tuple(panels), panel_inputs=panel_inputs[gid],
                              inputs=ins, outputs=tuple(outputs[gid]), is_join=is_join[gid],
                              branch=branch_of[gid]))
    for branch in branches:
        if branch.start is not None:
            gstates.append(GState(id=branch.start, panels=(), panel_inputs={}, inputs=(),
                                  outputs=tuple(object_outputs[branch.start]), is_join=False,
                                  branch=branch.id))
    return WorkflowGraph(workflow=workflow, gstates=tuple(gstates), branches=tuple(branches),
                         root=roots[0])


def count_wips(graph: WorkflowGraph) -> int:
    """The number of WIPs (MDP states) of a graph, without enumerating them: a leaf branch has its
    start and each of its gstates; a branch entered by a join has the product of the WIPs of the
    branches it joins (before the join) and then each of its own gstates."""
    joined: dict[int, list[int]] = {}
    for branch in graph.branches:
        if branch.joins_into is not None:
            joined.setdefault(branch.joins_into, []).append(branch.id)
    wips: dict[int, int] = {}
    pending = [graph.gstates[graph.root].branch]
    while pending:  # children before their branch, without recursion (joins may nest deeply)
        bid = pending[-1]
        waiting = [c for c in joined.get(bid, []) if c not in wips]
        if waiting:
            pending.extend(waiting)
            continue
        pending.pop()
        branch = graph.branches[bid]
        before = 1 if branch.start is not None else prod(wips[c] for c in joined.get(bid, []))
        wips[bid] = before + len(branch.gstates)
    return wips[graph.gstates[graph.root].branch]
