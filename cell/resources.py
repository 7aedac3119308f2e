"""Which of the cell's fixtures a product holds while it is built, and from which sub-action to which,
read from the product's data alone: the skills file's results and the product file's fixtures. A
schedule of several products at once shares each fixture among them (`scheduler/pipeline.py`).

A piece that a sub-action's result sets at a fixture's frame (`<fixture>.<site>`) holds the fixture
from the start of that sub-action, and so does every piece set, attached or screwed on it. The
fixture is free again when a later sub-action's result takes the last of them elsewhere: at that
sub-action's start (the piece is taken first), or at its end where the fixture says `freed_at =
"end"` (a press, worked on the piece until then). A piece a result sets back into a warehouse
(`cell.<warehouse>`: the glass on its foot, to be built on where it stands) holds that warehouse the
same way: the arms reach every cell of it between its pieces at the pitch the warehouse was laid out
for, not past another product's work standing there, taller than those pieces. So no other product
may work at it meanwhile either: a sub-action whose result sets a piece on one stocked in that
warehouse (the manual into a glass, which may still stand in its cell) works at it. Every way
through the workflow's alternatives is followed; each must hold a fixture over the same sub-actions.
"""

import itertools
from dataclasses import dataclass, replace

from cell.layout import BOX_SLOT, CELL_FRAME, Layout
from cell.subactions import PieceResult, SkillBook, SubAction
from twin.errors import InputFileError
from twin.graph import WorkflowGraph
from twin.mdp import robot_arms
from twin.workflow import Panel

# More ways through a workflow's alternatives than this are not followed one by one.
MAX_ROUTES = 10_000


@dataclass(frozen=True)
class FixtureHold:
    """A product holds `fixture` from the start of `taken_by` until the start of `freed_by` (its
    end with `freed_at_end`); `freed_by` None: until the product is finished."""

    fixture: str
    taken_by: str
    freed_by: str | None
    freed_at_end: bool
    # The product's other sub-actions that work at the fixture (a warehouse): no other product's
    # hold of it may overlap them.
    worked_by: tuple[str, ...] = ()


def routes(graph: WorkflowGraph) -> list[list[Panel]]:
    """Every way through the workflow's alternatives: its panels in an order that keeps precedence."""

    def ways(gstate: int) -> list[list[Panel]]:
        found = []
        node = graph.gstates[gstate]
        for panel in node.panels:
            needs = [n for n in node.panel_inputs[panel.id] if not graph.gstates[n].is_object]
            for combination in itertools.product(*(ways(n) for n in needs)):
                found.append([p for way in combination for p in way] + [panel])
                if len(found) > MAX_ROUTES:
                    raise InputFileError(graph.workflow.source, f"more than {MAX_ROUTES:,} ways through the "
                                         "workflow's alternatives: its fixtures' holds are not followed")
        return found

    return ways(graph.root)


# What a piece is set on: ("fixture", name: a fixture or `cell.<warehouse>`) or ("piece", name); None
# elsewhere (the box).
Base = tuple[str, str] | None


def _base(result: PieceResult, layout: Layout) -> Base:
    """What the result sets its piece on."""
    frame = result.at if result.at is not None else result.screwed_on
    if frame is None:
        return None if result.attached_to is None else ("piece", result.attached_to)
    owner = frame.split(".", 1)[0]
    if owner == CELL_FRAME:
        return ("fixture", frame)
    if frame == BOX_SLOT or owner not in layout.fixtures and owner not in layout.pieces:
        return None
    return ("fixture" if owner in layout.fixtures else "piece", owner)


def _fixture_under(piece: str, bases: dict[str, Base]) -> str | None:
    """The fixture a piece stands on, through the pieces it is set on."""
    seen = set()
    base = bases.get(piece)
    while base is not None and base[0] == "piece" and piece not in seen:
        seen.add(piece)
        piece = base[1]
        base = bases.get(piece)
    return base[1] if base is not None and base[0] == "fixture" else None


def _set_down(bases: dict[str, Base], sub_action: SubAction, layout: Layout) -> None:
    """What each piece a sub-action's results place, attach or screw is set on once it has ended."""
    for result in sub_action.results:
        if result.at is not None or result.screwed_on is not None or result.attached_to is not None:
            bases[result.piece] = _base(result, layout)


def _sub_action_names(graph: WorkflowGraph) -> list[str]:
    """The workflow's sub-actions, each once, on whichever way through its alternatives."""
    return list(dict.fromkeys(panel.name for gstate in graph.gstates for panel in gstate.panels))


def _route_holds(route: list[Panel], book: SkillBook, layout: Layout) -> list[FixtureHold]:
    """The holds of one way through the workflow, its sub-actions' results applied in turn."""
    bases: dict[str, Base] = {}
    taken: dict[str, str] = {}
    holds = []
    for panel in route:
        before = {_fixture_under(piece, bases) for piece in bases} - {None}
        _set_down(bases, book.sub_action(panel.name), layout)
        after = {_fixture_under(piece, bases) for piece in bases} - {None}
        for fixture in sorted(after - before):
            if fixture in taken or any(h.fixture == fixture for h in holds):
                raise InputFileError(book.source, f"fixture {fixture} is taken a second time by one product "
                                     f"({panel.name}): one hold per fixture and product is modelled",
                                     f"[{panel.name}]")
            taken[fixture] = panel.name
        for fixture in sorted(before - after):
            holds.append(FixtureHold(fixture, taken.pop(fixture), panel.name,
                                     fixture in layout.fixtures and layout.fixtures[fixture].freed_at == "end"))
    holds += [FixtureHold(fixture, taker, None, False) for fixture, taker in taken.items()]
    return sorted(holds, key=lambda h: h.fixture)


def fixture_holds(book: SkillBook, layout: Layout, graph: WorkflowGraph) -> tuple[FixtureHold, ...]:
    """The fixtures one product holds, the same on every way through its workflow."""
    holds = None
    for route in routes(graph):
        these = _route_holds(route, book, layout)
        if holds is not None and these != holds:
            differ = next(h for h in these + holds if (h in these) != (h in holds))
            raise InputFileError(book.source, f"fixture {differ.fixture} is held over other sub-actions on "
                                 "another way through the workflow: one hold per fixture and product, the same "
                                 "on every way, is modelled", f"[{differ.taken_by}]")
        holds = these
    return tuple(_with_work(hold, book, layout, graph) for hold in holds or ())


def _with_work(hold: FixtureHold, book: SkillBook, layout: Layout, graph: WorkflowGraph) -> FixtureHold:
    """A warehouse's hold with the product's other sub-actions that set a piece on a piece stocked there."""
    owner, _, warehouse = hold.fixture.partition(".")
    if owner != CELL_FRAME:
        return hold
    stocked = layout.warehouses[warehouse].piece
    work = tuple(name for name in _sub_action_names(graph) if name not in (hold.taken_by, hold.freed_by)
                 and any((r.at or r.screwed_on or "").split(".", 1)[0] == stocked for r in book.sub_action(name).results))
    return replace(hold, worked_by=work)


def shared_elements(layout: Layout) -> tuple[str, ...]:
    """The warehouses and fixtures that both arms reach (their targets name both): between the arms."""
    elements = {**layout.warehouses, **layout.fixtures}
    return tuple(name for name, element in elements.items()
                 if {target.arm for target in element.targets} >= {"left", "right"})


def _element_of(frame: str, bases: dict[str, Base], layout: Layout) -> str | None:
    """The warehouse or fixture a frame is at, its piece where it stands at this point of a route
    (where none of the sub-actions before moved it: its warehouse)."""
    owner, _, site = frame.partition(".")
    if owner == CELL_FRAME:
        return site
    if owner in layout.fixtures:
        return owner
    if owner not in layout.pieces:
        return None  # the box
    if owner not in bases:
        return next((name for name, w in layout.warehouses.items() if w.piece == owner), None)
    under = _fixture_under(owner, bases)
    return None if under is None else under.partition(".")[2] or under


def shared_zone_work(book: SkillBook, layout: Layout, graph: WorkflowGraph) -> frozenset[tuple[str, str]]:
    """(sub-action, arm) of every arm's part of a sub-action whose steps work at an element both arms
    reach (`shared_elements`), on any way through the workflow: two of them by different arms,
    working side by side there, reach into each other's way (the arms' elbows and grippers over the
    same few centimetres), so at most one runs at a time unless they are one bimanual sub-action."""
    shared = set(shared_elements(layout))
    work = set()
    for route in routes(graph):
        bases: dict[str, Base] = {}
        for panel in route:
            sub_action = book.sub_action(panel.name)
            before = dict(bases)
            _set_down(bases, sub_action, layout)
            for agent, steps in sub_action.arms.items():
                frames = [value for step in steps for key, value in step.args.items()
                          if key in ("from", "at", "piece") and isinstance(value, str)]
                # A piece named is worked on where it was and where the sub-action leaves it.
                if any(_element_of(frame, at, layout) in shared for frame in frames for at in (before, bases)):
                    work.add((panel.name, agent))
    return frozenset(work)


def loose_after_robot_moves(book: SkillBook, layout: Layout, graph: WorkflowGraph) -> tuple[tuple[str, str], ...]:
    """(sub-action, sub-action) pairs: the first sets a piece loose (neither attached nor screwed) on
    another piece, the second moves that other piece. A human carries it with what rests in it; an
    arm drags and swings it (Press_Glass draws the glass out from under the ram by its wall), and a
    rolled manual standing loose in it falls over: where the mover is a robot's, the loose piece goes
    in after it."""
    names = _sub_action_names(graph)
    results = [r for name in names for r in book.sub_action(name).results]
    # Loose for good: no result attaches it to anything or screws it on (the glass on its foot is
    # pressed on later; the manual stays loose in the glass).
    fixed = {r.piece for r in results if r.attached_to is not None or r.screwed_on is not None}
    pairs = []
    for loose in names:
        for result in book.sub_action(loose).results:
            under = (result.at or "").split(".", 1)[0]
            if under in layout.pieces and result.piece not in fixed:
                pairs += [(loose, mover) for mover in names if mover != loose and book.sub_action(mover).arms
                          and under in book.sub_action(mover).pieces and result.piece not in book.sub_action(mover).pieces]
    return tuple(dict.fromkeys(pairs))


@dataclass(frozen=True)
class ArmRules:
    """How the arms' work is kept apart where the products' data says they would meet or spill:
    `zone`, the (sub-action, arm) that work between the arms, one at a time (`shared_zone_work`);
    `loose_after`, the (sub-action, sub-action) pairs of a loose piece set only after a robot's
    move of what it rests on (`loose_after_robot_moves`), where `arms` make that move."""

    zone: frozenset[tuple[str, str]] = frozenset()
    loose_after: tuple[tuple[str, str], ...] = ()
    # The workflow's sub-agents that are the robot's arms (`twin.mdp.robot_arms`).
    arms: frozenset[str] = frozenset()


def arm_rules(book: SkillBook, layout: Layout, graph: WorkflowGraph) -> ArmRules:
    return ArmRules(shared_zone_work(book, layout, graph), loose_after_robot_moves(book, layout, graph),
                    frozenset(robot_arms(graph.workflow.sub_agents)))
