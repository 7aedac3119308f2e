"""Which of the cell's fixtures a product holds while it is built, and from which sub-action to which,
read from the product's data alone: the skills file's results and the product file's fixtures. A
schedule of several products at once shares each fixture among them (`scheduler/pipeline.py`).

A piece that a sub-action's result sets at a fixture's frame (`<fixture>.<site>`) holds the fixture
from the start of that sub-action, and so does every piece set, attached or screwed on it. The
fixture is free again when a later sub-action's result takes the last of them elsewhere: at that
sub-action's start (the piece is taken first), or at its end where the fixture says `freed_at =
"end"` (a press, worked on the piece until then). Every way through the workflow's alternatives is
followed; each must hold a fixture over the same sub-actions.
"""

import itertools
from dataclasses import dataclass

from cell.layout import BOX_SLOT, Layout
from cell.subactions import PieceResult, SkillBook
from twin.errors import InputFileError
from twin.graph import WorkflowGraph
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


# What a piece is set on: ("fixture", name) or ("piece", name); None elsewhere (a warehouse's cell, the box).
Base = tuple[str, str] | None


def _base(result: PieceResult, layout: Layout) -> Base:
    """What the result sets its piece on."""
    frame = result.at if result.at is not None else result.screwed_on
    if frame is None:
        return None if result.attached_to is None else ("piece", result.attached_to)
    owner = frame.split(".", 1)[0]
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


def _route_holds(route: list[Panel], book: SkillBook, layout: Layout) -> list[FixtureHold]:
    """The holds of one way through the workflow, its sub-actions' results applied in turn."""
    bases: dict[str, Base] = {}
    taken: dict[str, str] = {}
    holds = []
    for panel in route:
        before = {_fixture_under(piece, bases) for piece in bases} - {None}
        for result in book.sub_action(panel.name).results:
            if result.at is not None or result.screwed_on is not None or result.attached_to is not None:
                bases[result.piece] = _base(result, layout)
        after = {_fixture_under(piece, bases) for piece in bases} - {None}
        for fixture in sorted(after - before):
            if fixture in taken or any(h.fixture == fixture for h in holds):
                raise InputFileError(book.source, f"fixture {fixture} is taken a second time by one product "
                                     f"({panel.name}): one hold per fixture and product is modelled",
                                     f"[{panel.name}]")
            taken[fixture] = panel.name
        for fixture in sorted(before - after):
            holds.append(FixtureHold(fixture, taken.pop(fixture), panel.name,
                                     layout.fixtures[fixture].freed_at == "end"))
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
    return tuple(holds or ())
