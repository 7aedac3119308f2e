"""Write workflows in the draw.io convention of design.md: generated workflows for studies and tests."""

import base64
import urllib.parse
import zlib
from dataclasses import dataclass, field
from math import prod
from xml.sax.saxutils import quoteattr

PANEL_W, PANEL_H = 170, 80
CIRCLE = 22
AGENT_COLOURS = ("#f8cecc", "#dae8fc", "#d5e8d4", "#fff2cc", "#e1d5e7")


@dataclass
class PanelSpec:
    id: str
    name: str
    selected: set[str]
    x: float
    y: float


@dataclass
class DrawingSpec:
    sub_agents: tuple[str, ...]
    objects: list[tuple[str, str, float, float]] = field(default_factory=list)
    panels: list[PanelSpec] = field(default_factory=list)
    arrows: list[tuple[str, str]] = field(default_factory=list)
    connectors: list[tuple[str, str]] = field(default_factory=list)


def _cell(attrs: dict[str, str], geometry: str | None, wrap: bool) -> str:
    label = attrs.pop("value", "")
    cell_id = attrs.pop("id")
    body = "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())
    inner = f"<mxGeometry {geometry} as=\"geometry\"/>" if geometry else ""
    if wrap:
        return (f"<UserObject label={quoteattr(label)} id={quoteattr(cell_id)}>"
                f"<mxCell{body}>{inner}</mxCell></UserObject>")
    return f"<mxCell id={quoteattr(cell_id)} value={quoteattr(label)}{body}>{inner}</mxCell>"


def model_xml(spec: DrawingSpec, *, html_labels: bool = False, circles_as_children: bool = True,
              wrap_in_user_objects: bool = False) -> str:
    """The <mxGraphModel> of a drawing."""
    cells = ['<mxCell id="0"/>', '<mxCell id="1" parent="0"/>']
    label = (lambda text: f"<b>{text}</b><br>") if html_labels else (lambda text: text)
    html_flag = "html=1;" if html_labels else ""
    for oid, name, x, y in spec.objects:
        cells.append(_cell({"id": oid, "value": label(name), "vertex": "1", "parent": "1",
                            "style": f"rounded=1;whiteSpace=wrap;{html_flag}fillColor=#f5f5f5;"},
                           f'x="{x}" y="{y}" width="100" height="40"', wrap_in_user_objects))
    for panel in spec.panels:
        cells.append(_cell({"id": panel.id, "value": label(panel.name), "vertex": "1", "parent": "1",
                            "style": f"rounded=0;whiteSpace=wrap;{html_flag}verticalAlign=top;"},
                           f'x="{panel.x}" y="{panel.y}" width="{PANEL_W}" height="{PANEL_H}"',
                           wrap_in_user_objects))
        step = PANEL_W / (len(spec.sub_agents) + 1)
        for k, agent in enumerate(spec.sub_agents):
            fill = AGENT_COLOURS[k % len(AGENT_COLOURS)] if agent in panel.selected else "none"
            cx, cy = step * (k + 1) - CIRCLE / 2, PANEL_H - CIRCLE - 18
            parent = panel.id if circles_as_children else "1"
            if not circles_as_children:
                cx, cy = cx + panel.x, cy + panel.y
            cells.append(_cell({"id": f"{panel.id}-{agent}", "value": agent, "vertex": "1",
                                "parent": parent,
                                "style": f"ellipse;whiteSpace=wrap;fillColor={fill};fontSize=8;"
                                         "labelPosition=center;verticalLabelPosition=bottom;"
                                         "align=center;verticalAlign=top;"},
                               f'x="{cx}" y="{cy}" width="{CIRCLE}" height="{CIRCLE}"', False))
    edge_style = "edgeStyle=orthogonalEdgeStyle;rounded=0;html=1;endArrow=block;"
    for n, (source, target) in enumerate(spec.arrows):
        cells.append(_cell({"id": f"arrow-{n}", "value": "", "edge": "1", "parent": "1",
                            "source": source, "target": target, "style": edge_style},
                           'relative="1"', False))
    for n, (source, target) in enumerate(spec.connectors):
        cells.append(_cell({"id": f"connector-{n}", "value": "", "edge": "1", "parent": "1",
                            "source": source, "target": target,
                            "style": "dashed=1;html=1;endArrow=none;strokeColor=#666666;"},
                           'relative="1"', False))
    return ('<mxGraphModel dx="1400" dy="900" grid="1" gridSize="10" page="1" pageWidth="1654" '
            f'pageHeight="1169"><root>{"".join(cells)}</root></mxGraphModel>')


def compress(xml: str) -> str:
    """draw.io's compressed diagram: base64 of raw deflate of the URL-encoded XML."""
    deflater = zlib.compressobj(9, zlib.DEFLATED, -zlib.MAX_WBITS)
    raw = deflater.compress(urllib.parse.quote(xml, safe="").encode("ascii")) + deflater.flush()
    return base64.b64encode(raw).decode("ascii")


def drawio_file(spec: DrawingSpec, *, compressed: bool = False, name: str = "workflow",
                **options: bool) -> str:
    """A whole .drawio file holding one page."""
    model = model_xml(spec, **options)
    body = compress(model) if compressed else model
    return (f'<mxfile host="yumi-cell"><diagram id="page-1" name={quoteattr(name)}>{body}'
            "</diagram></mxfile>\n")


@dataclass(frozen=True)
class Arm:
    """One alternative sequence of a layer: `length` panels in a row, its first panel fed by the end
    of the layer `back` layers before the previous one (0: the previous layer; past the first layer:
    the branch's object), so that alternatives start at different depths."""

    length: int = 1
    back: int = 0


Layer = int | tuple[Arm, ...]  # an int w: w alternative single panels fed by the previous layer


def layer_arms(layer: Layer) -> tuple[Arm, ...]:
    return (Arm(),) * layer if isinstance(layer, int) else layer


@dataclass(frozen=True)
class LayeredShape:
    """A layered workflow: 1 or more independent branches, each a chain of layers, meeting in a join
    panel followed by a tail. A layer is one panel, or alternative sequences (arms) whose last panels
    are joined by connectors (one WIP); the first arm is fed by the previous layer."""

    sub_agents: tuple[str, ...]
    layers: tuple[tuple[Layer, ...], ...]  # per branch, per layer
    tail: int
    selections: tuple[frozenset[str], ...]  # one per panel, in `panel_ids()` order

    @property
    def has_join(self) -> bool:
        return len(self.layers) > 1

    def _arm_panels(self) -> list[tuple[int, int, int, list[str]]]:
        """(branch, layer, arm, panel ids of the arm) for every arm, in drawing order."""
        return [(b, l, a, [f"b{b}l{l}a{a}s{s}" for s in range(arm.length)])
                for b, branch in enumerate(self.layers) for l, layer in enumerate(branch)
                for a, arm in enumerate(layer_arms(layer))]

    def panel_ids(self) -> list[str]:
        ids = [pid for *_, arm in self._arm_panels() for pid in arm]
        ids += ["join"] if self.has_join else []
        return ids + [f"tail{t}" for t in range(self.tail)]

    def expected_states(self) -> int:
        """Independent branches only: the product of per-branch positions, then the join and tail.
        A branch's positions: its start, each layer's end WIP and each arm's inner panels."""
        positions = [1 + sum(1 + sum(arm.length - 1 for arm in layer_arms(layer)) for layer in branch)
                     for branch in self.layers]
        if not self.has_join:
            return positions[0] + self.tail
        return prod(positions) + 1 + self.tail

    def spec(self) -> DrawingSpec:
        spec = DrawingSpec(sub_agents=self.sub_agents)
        selection = dict(zip(self.panel_ids(), self.selections))
        dx, dy = PANEL_W + 60, PANEL_H + 50
        rows = 1 + max(len(layer_arms(layer)) for branch in self.layers for layer in branch)
        widths = [[max(arm.length for arm in layer_arms(layer)) for layer in branch]
                  for branch in self.layers]
        # ends[b][l]: the last panels of the arms of layer l in branch b (one WIP, connected).
        ends: list[list[list[str]]] = [[[] for _ in branch] for branch in self.layers]
        for b, l, a, arm_ids in self._arm_panels():
            arm = layer_arms(self.layers[b][l])[a]
            feeder = l - 1 - arm.back
            previous = ends[b][feeder] if feeder >= 0 else [f"piece{b}"]
            column = sum(widths[b][:l])
            for s, pid in enumerate(arm_ids):
                spec.panels.append(PanelSpec(pid, f"B{b}_Step{l}_{'ABCDE'[a]}{s}", set(selection[pid]),
                                             160 + dx * (column + s), 40 + dy * (rows * b + a)))
                spec.arrows.extend((src, pid) for src in previous)
                previous = [pid]
            if ends[b][l]:
                spec.connectors.append((ends[b][l][-1], arm_ids[-1]))
            ends[b][l].append(arm_ids[-1])
        spec.objects = [(f"piece{b}", f"Piece {b}", 20, 40 + dy * rows * b)
                        for b in range(len(self.layers))]
        column = 160 + dx * max(sum(branch_widths) for branch_widths in widths)
        chain = [pid for pid in self.panel_ids() if pid == "join" or pid.startswith("tail")]
        previous = [p for branch in ends for p in branch[-1]]
        for n, pid in enumerate(chain):
            name = "Join" if pid == "join" else f"Tail_{pid[4:]}"
            spec.panels.append(PanelSpec(pid, name, set(selection[pid]), column + dx * n, 40))
            spec.arrows.extend((src, pid) for src in previous)
            previous = [pid]
        return spec
