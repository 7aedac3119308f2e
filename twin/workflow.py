"""Read a draw.io workflow (the drawing convention of thesis §6.2) into typed dataclasses.

The four graphical elements of thesis §6.2 (figure 6.2): objects, action panels holding one circle
per sub-agent, arrows (precedence) and dashed connectors (two panels leading to the same WIP).
"""

import base64
import math
import re
import urllib.parse
import zlib
from dataclasses import dataclass
from pathlib import Path

from lxml import etree, html

from twin.errors import WorkflowError
from twin.inputs import read_input

# A draw.io page is a few hundred kB at most; refuse decompression bombs long before memory runs out.
_MAX_DIAGRAM_BYTES = 64 * 1024 * 1024
_WHITE_FILLS = {"", "none", "white", "#fff", "#ffffff", "default"}
Box = tuple[float, float, float, float]  # x, y, width, height
WAIT = "Wait"  # the sub-action of an idle sub-agent: reserved, no panel may be named so


@dataclass(frozen=True)
class Panel:
    """An action panel: a sub-action and the sub-agents whose circle is selected (filled)."""

    id: str
    name: str
    selected: tuple[str, ...]


@dataclass(frozen=True)
class WorkflowObject:
    """A piece of the product entering the assembly; it only has outgoing arrows."""

    id: str
    name: str


@dataclass(frozen=True)
class Edge:
    """An arrow (precedence constraint) or a dashed connector (same WIP), between cell ids."""

    id: str
    source: str
    target: str


@dataclass(frozen=True)
class Workflow:
    """A parsed workflow; sub-agents are in the order their circles first appear in the drawing."""

    path: str
    sub_agents: tuple[str, ...]
    objects: tuple[WorkflowObject, ...]
    panels: tuple[Panel, ...]
    arrows: tuple[Edge, ...]
    connectors: tuple[Edge, ...]
    page: str  # the name of the page read
    ignored_pages: tuple[str, ...]  # the other pages of the file, when none was asked for

    def element(self, cell_id: str) -> str:
        """A description of a cell for error messages: its id and label."""
        for item in (*self.panels, *self.objects):
            if item.id == cell_id:
                kind = "panel" if isinstance(item, Panel) else "object"
                return f"{kind} '{item.name}' (cell {cell_id})"
        return f"cell {cell_id}"


@dataclass
class _Cell:
    id: str
    label: str
    style: dict[str, str]
    parent: str | None
    vertex: bool
    edge: bool
    source: str | None
    target: str | None
    x: float = 0.0
    y: float = 0.0
    width: float = 0.0
    height: float = 0.0

    @property
    def is_ellipse(self) -> bool:
        return "ellipse" in self.style or self.style.get("shape") == "ellipse"


def _secure_parser(**options: object) -> etree.XMLParser:
    # No entity expansion, no DTD loading, no network: a drawing is data, never instructions.
    return etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True,
                           dtd_validation=False, huge_tree=False, remove_comments=True, **options)


class _DoctypeSeen(Exception):
    pass


class _RootReached(Exception):
    pass


class _DoctypeProbe:
    """A parser target that stops at the DOCTYPE, before any entity is declared or expanded, or at
    the root element, where a DOCTYPE can no longer come. libxml2 decodes the input, so this holds
    for every encoding (UTF-16 with or without BOM, UTF-32, ...)."""

    def doctype(self, *_: object) -> None:
        raise _DoctypeSeen

    def start(self, *_: object) -> None:
        raise _RootReached

    def close(self) -> None:
        return None


def _parse_xml(data: bytes, path: str, what: str) -> etree._Element:
    try:
        etree.fromstring(data, _secure_parser(target=_DoctypeProbe()))
    except _DoctypeSeen:
        raise WorkflowError(path, f"{what} has a DOCTYPE declaration; draw.io files have none and "
                                  "entities are refused") from None
    except (_RootReached, etree.XMLSyntaxError):
        pass  # no DOCTYPE; a syntax error is reported by the real parse below
    try:
        return etree.fromstring(data, _secure_parser())
    except etree.XMLSyntaxError as error:
        raise WorkflowError(path, f"{what} is not well-formed XML: {error.msg}") from None


def _inflate_diagram(text: str, path: str, diagram_name: str) -> bytes:
    """A compressed diagram is base64 of raw deflate of the URL-encoded model XML."""
    element = f"diagram '{diagram_name}'"
    try:
        raw = base64.b64decode("".join(text.split()), validate=True)
        inflater = zlib.decompressobj(-zlib.MAX_WBITS)
        inflated = inflater.decompress(raw, _MAX_DIAGRAM_BYTES)
    except (ValueError, zlib.error) as error:
        raise WorkflowError(path, f"compressed content cannot be decoded: {error}", element) from None
    if inflater.unconsumed_tail:
        raise WorkflowError(path, f"decompressed content exceeds {_MAX_DIAGRAM_BYTES} bytes", element)
    return urllib.parse.unquote(inflated.decode("latin-1")).encode("utf-8")


def _page_name(diagram: etree._Element, number: int) -> str:
    return diagram.get("name") or diagram.get("id") or str(number)


def _select_page(root: etree._Element, path: str, page: str | None
                 ) -> tuple[etree._Element, str, tuple[str, ...]]:
    """The <diagram> to read, its name and the pages left unread: `page` names a page or gives its
    number (1 is the first); without it the first page is read and the others are reported."""
    diagrams = root.findall("diagram")
    if not diagrams:
        raise WorkflowError(path, "draw.io file holds no <diagram>")
    names = [_page_name(d, n) for n, d in enumerate(diagrams, start=1)]
    if page is None:
        return diagrams[0], names[0], tuple(names[1:])
    if page in names:
        index = names.index(page)
    elif page.isdigit() and 1 <= int(page) <= len(diagrams):
        index = int(page) - 1
    else:
        listed = ", ".join(f"{n + 1} '{name}'" for n, name in enumerate(names))
        raise WorkflowError(path, f"no page '{page}'; the pages are {listed}")
    return diagrams[index], names[index], ()


def _graph_model(root: etree._Element, path: str, page: str | None
                 ) -> tuple[etree._Element, str, tuple[str, ...]]:
    """The <mxGraphModel> of the page to read, the page's name and the pages left unread."""
    if root.tag == "mxGraphModel":
        if page not in (None, "1"):
            raise WorkflowError(path, f"no page '{page}'; the file holds one bare <mxGraphModel>")
        return root, "1", ()
    if root.tag != "mxfile":
        raise WorkflowError(path, f"not a draw.io file (root element <{root.tag}>, "
                                  "expected <mxfile> or <mxGraphModel>)")
    diagram, name, ignored = _select_page(root, path, page)
    model = diagram.find("mxGraphModel")
    if model is not None:
        return model, name, ignored
    if not (diagram.text or "").strip():
        raise WorkflowError(path, "diagram is empty", f"diagram '{name}'")
    inner = _parse_xml(_inflate_diagram(diagram.text, path, name), path, f"diagram '{name}'")
    if inner.tag != "mxGraphModel":
        raise WorkflowError(path, f"diagram holds <{inner.tag}>, expected <mxGraphModel>",
                            f"diagram '{name}'")
    return inner, name, ignored


def _parse_style(style: str) -> dict[str, str]:
    entries: dict[str, str] = {}
    for part in style.split(";"):
        if part:
            key, _, value = part.partition("=")
            entries[key.strip()] = value.strip()
    return entries


def plain_label(value: str) -> str:
    """The text of a label that may hold HTML (draw.io's html=1 labels), whitespace collapsed."""
    if "<" in value or "&" in value:
        value = html.fragment_fromstring(value, create_parent="div").text_content()
    return " ".join(value.replace("\xa0", " ").split())


def _read_cells(model: etree._Element, path: str) -> list[_Cell]:
    root = model.find("root")
    if root is None:
        raise WorkflowError(path, "<mxGraphModel> has no <root>")
    cells: list[_Cell] = []
    seen_ids: set[str] = set()
    styles: dict[str, dict[str, str]] = {}  # a drawing repeats a few styles many times
    for node in root:
        if not isinstance(node.tag, str):
            continue
        # <object>/<UserObject> wrap an mxCell and carry its id and label.
        wrapper = node if node.tag in ("object", "UserObject") else None
        cell = node.find("mxCell") if wrapper is not None else node
        if cell is None or cell.tag != "mxCell":
            continue
        owner = wrapper if wrapper is not None else cell
        cell_id = owner.get("id")
        if cell_id is None:
            raise WorkflowError(path, f"a <{owner.tag}> at line {owner.sourceline} has no id")
        if cell_id in seen_ids:
            raise WorkflowError(path, f"duplicate cell id '{cell_id}' (line {owner.sourceline})")
        seen_ids.add(cell_id)
        label = owner.get("label", "") if wrapper is not None else cell.get("value", "")
        geometry = next((child for child in cell if child.tag == "mxGeometry"), None)
        style = cell.get("style", "")
        if style not in styles:
            styles[style] = _parse_style(style)
        parsed = _Cell(
            id=cell_id, label=plain_label(label), style=styles[style],
            parent=cell.get("parent"), vertex=cell.get("vertex") == "1", edge=cell.get("edge") == "1",
            source=cell.get("source"), target=cell.get("target"),
        )
        if geometry is not None:
            get = geometry.attrib.get
            try:
                box = [float(get(key, "0")) for key in ("x", "y", "width", "height")]
            except ValueError:
                raise WorkflowError(path, "geometry is not numeric", f"cell {cell_id}") from None
            if not all(map(math.isfinite, box)):
                raise WorkflowError(path, "geometry is not a finite number", f"cell {cell_id}")
            parsed.x, parsed.y, parsed.width, parsed.height = box
        cells.append(parsed)
    return cells


def _absolute_boxes(cells: dict[str, _Cell], path: str) -> dict[str, Box]:
    """Vertex geometry is relative to a vertex parent (children of panels, groups). Iterative, so
    that parent chains of any depth, listed in any order, resolve in linear time."""
    offsets: dict[str, tuple[float, float]] = {}  # absolute (x, y) of each resolved vertex
    for cell in cells.values():
        if not cell.vertex or cell.id in offsets:
            continue
        chain: list[_Cell] = []  # unresolved ancestors, child first
        node: _Cell | None = cell
        while node is not None and node.vertex and node.id not in offsets:
            chain.append(node)
            if len(chain) > len(cells):  # every cell visited and still climbing: a loop
                raise WorkflowError(path, "cell parents form a cycle", f"cell {node.id}")
            node = cells.get(node.parent or "")
        px, py = offsets[node.id] if node is not None and node.id in offsets else (0.0, 0.0)
        for member in reversed(chain):
            px, py = px + member.x, py + member.y
            offsets[member.id] = (px, py)
    return {cid: (x, y, cells[cid].width, cells[cid].height) for cid, (x, y) in offsets.items()}


def _contains(outer: Box, point: tuple[float, float]) -> bool:
    ox, oy, ow, oh = outer
    return ox <= point[0] <= ox + ow and oy <= point[1] <= oy + oh


class _RectangleIndex:
    """Rectangles bucketed on a grid of about their own size, so that finding those around a point
    looks at a few candidates, not at every rectangle. The few rectangles spanning many grid cells
    (a frame around the whole drawing) are checked for every point instead."""

    _MAX_CELLS_SPANNED = 64

    def __init__(self, boxes: list[Box]) -> None:
        self.boxes = boxes
        sizes = sorted(max(w, h) for _, _, w, h in boxes)
        self.cell = max(sizes[len(sizes) // 2], 1.0) if sizes else 1.0
        self.grid: dict[tuple[int, int], list[int]] = {}
        self.spanning: list[int] = []
        for index, (x, y, w, h) in enumerate(boxes):
            (x0, y0), (x1, y1) = self._key(x, y), self._key(x + w, y + h)
            if (x1 - x0 + 1) * (y1 - y0 + 1) > self._MAX_CELLS_SPANNED:
                self.spanning.append(index)
                continue
            for gx in range(x0, x1 + 1):
                for gy in range(y0, y1 + 1):
                    self.grid.setdefault((gx, gy), []).append(index)

    def _key(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.cell), math.floor(y / self.cell)

    def around(self, point: tuple[float, float]) -> list[int]:
        """Indices of the rectangles that contain `point`, in increasing order."""
        candidates = sorted({*self.grid.get(self._key(*point), ()), *self.spanning})
        return [i for i in candidates if _contains(self.boxes[i], point)]


def _is_selected(circle: _Cell) -> bool:
    return circle.style.get("fillColor", "").lower() not in _WHITE_FILLS


def read_workflow(path: str | Path, page: str | None = None) -> Workflow:
    """Parse one page of a `.drawio` file (plain or compressed) into a `Workflow`: the page named or
    numbered by `page`, else the first. Bad input is a WorkflowError."""
    path = str(path)
    data = read_input(path, lambda message: WorkflowError(path, message))
    if not data.strip():
        raise WorkflowError(path, "file is empty")
    model, page_name, ignored_pages = _graph_model(_parse_xml(data, path, "file"), path, page)
    cells = {cell.id: cell for cell in _read_cells(model, path)}
    boxes = _absolute_boxes(cells, path)
    vertices = [c for c in cells.values() if c.vertex and not (cells.get(c.parent or "") or c).edge]
    circles = [c for c in vertices if c.is_ellipse]
    rectangles = [c for c in vertices if not c.is_ellipse]

    # A circle belongs to the panel it is a child of, else to the smallest rectangle around its
    # centre (the first drawn, of equal ones).
    owner_of: dict[str, str] = {}
    index = _RectangleIndex([boxes[r.id] for r in rectangles])
    for circle in circles:
        parent = cells.get(circle.parent or "")
        if parent is not None and parent.vertex and not parent.is_ellipse:
            owner_of[circle.id] = parent.id
            continue
        x, y, w, h = boxes[circle.id]
        around = index.around((x + w / 2, y + h / 2))
        if around:
            smallest = min(around, key=lambda i: index.boxes[i][2] * index.boxes[i][3])
            owner_of[circle.id] = rectangles[smallest].id

    sub_agents: list[str] = []
    circles_of: dict[str, list[_Cell]] = {}
    for circle in circles:
        if circle.id in owner_of:
            circles_of.setdefault(owner_of[circle.id], []).append(circle)
            if circle.label and circle.label not in sub_agents:
                sub_agents.append(circle.label)

    panels = [_panel(cells[pid], members, sub_agents, path) for pid, members in circles_of.items()]
    panel_ids = {p.id for p in panels}
    edges = [c for c in cells.values() if c.edge]
    # Edge endpoints on a circle mean its panel.
    endpoint = {**{cid: pid for cid, pid in owner_of.items()}, **{pid: pid for pid in panel_ids}}
    edge_ends = {c.source for c in edges} | {c.target for c in edges}
    objects = [
        WorkflowObject(id=r.id, name=r.label or r.id)
        for r in rectangles
        if r.id not in panel_ids and r.id in edge_ends
    ]
    for obj in objects:
        endpoint[obj.id] = obj.id

    arrows: list[Edge] = []
    connectors: list[Edge] = []
    for cell in edges:
        dashed = cell.style.get("dashed") == "1"
        kind = "connector" if dashed else "arrow"
        ends = []
        for side, ref in (("source", cell.source), ("target", cell.target)):
            if not ref:
                raise WorkflowError(path, f"{kind} has no {side}", f"{kind} {cell.id}")
            if ref not in endpoint:
                raise WorkflowError(path, f"{kind} {side} '{ref}' does not exist or is neither "
                                          "a panel nor an object", f"{kind} {cell.id}")
            ends.append(endpoint[ref])
        (connectors if dashed else arrows).append(Edge(cell.id, ends[0], ends[1]))

    if not panels:
        raise WorkflowError(path, "the drawing holds no action panel (a rectangle with circles)")
    return Workflow(path=path, sub_agents=tuple(sub_agents), objects=tuple(objects),
                    panels=tuple(panels), arrows=tuple(arrows), connectors=tuple(connectors),
                    page=page_name, ignored_pages=ignored_pages)


def _panel(cell: _Cell, circles: list[_Cell], sub_agents: list[str], path: str) -> Panel:
    name = cell.label
    element = f"panel '{name}' (cell {cell.id})" if name else f"panel (cell {cell.id})"
    if not name:
        raise WorkflowError(path, "panel has no sub-action name", element)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", name):
        raise WorkflowError(path, "sub-action name must be one word of letters, digits, '_' or '-'",
                            element)
    if name == WAIT:
        raise WorkflowError(path, f"'{WAIT}' is reserved for an idle sub-agent; rename the panel",
                            element)
    labels = [c.label for c in circles]
    if "" in labels:
        raise WorkflowError(path, "a circle has no sub-agent label", element)
    if len(set(labels)) != len(labels):
        raise WorkflowError(path, f"two circles name the same sub-agent ({', '.join(labels)})", element)
    selected = tuple(agent for agent in sub_agents
                     for c in circles if c.label == agent and _is_selected(c))
    if not selected:
        raise WorkflowError(path, "no sub-agent is selected (fill the circle of each sub-agent "
                                  "that can execute it)", element)
    return Panel(id=cell.id, name=name, selected=selected)
