"""The cell layout data file (`assets/cell/layout.toml`): parsed, checked and turned into poses."""

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twin.errors import InputFileError

DEFAULT_LAYOUT = Path(__file__).resolve().parents[1] / "assets" / "cell" / "layout.toml"
ARMS = ("right", "left")
# The 8 pieces of the Domyos shaker 500 ml (thesis §4.2); the caps support is shaped for the caps.
SHAKER_PIECES = ("glass", "foot", "large_cap", "small_cap", "filter", "vortex", "manual", "label")
GEOM_TYPES = ("box", "cylinder", "capsule", "sphere")
# Thesis table 4.2 (assets/cell/README.md, "who uses what"): the pieces each arm picks from a
# warehouse, and the static elements it works at; each needs a target for that arm.
ARM_PIECES = {"right": ("small_cap", "large_cap", "vortex", "label", "manual"),
              "left": ("glass", "filter", "manual")}
ARM_ELEMENTS = {"right": ("caps_support",), "left": ("caps_support", "hand_press", "box")}
# The robot's base on the table: the datasheet footprint, 0.399 m deep (x) and 0.496 m wide (y),
# centred 0.07 m behind the base origin (base_collision in assets/yumi/yumi.xml).
ROBOT_FOOTPRINT_SIZE = np.array([0.399, 0.496])
ROBOT_FOOTPRINT_OFFSET = np.array([-0.07, 0.0])
# A ring is written as one entry and built from box segments around the piece's z axis.
RING = "ring"
TOOLS = ("tcp", "vacuum")


class LayoutError(InputFileError):
    """A layout file that cannot be read or lacks what the cell needs."""

    def __init__(self, path: object, element: str, message: str) -> None:
        super().__init__(path, message, element)


@dataclass(frozen=True)
class Target:
    """A grasp or press pose: the tool's site (`tcp` or `vacuum`) at `at` from an element's reference
    point, tool pointing down."""

    arm: str
    at: np.ndarray
    yaw_deg: float
    tool: str = "tcp"


@dataclass(frozen=True)
class PieceGeom:
    type: str
    size: tuple[float, ...]
    pos: np.ndarray
    mass: float
    yaw: float = 0.0  # rad about the piece's z (ring segments)


@dataclass(frozen=True)
class Thread:
    """A thread on a piece: `pos` where the mating piece's face ends up, `inward` (+1/-1) the sign of
    the piece's z that points into the thread, `pitch` in m per turn, `turns` to screw it home."""

    name: str
    pos: np.ndarray
    inward: int
    pitch: float
    turns: float

    @property
    def travel(self) -> float:
        return self.pitch * self.turns


@dataclass(frozen=True)
class PieceKind:
    """One kind of shaker piece: primitives in a frame at the centre of the piece's bottom face."""

    name: str
    rgba: tuple[float, float, float, float]
    geoms: tuple[PieceGeom, ...]
    sites: dict[str, np.ndarray]
    thread: Thread | None = None
    site_normals: dict[str, np.ndarray] = field(default_factory=dict)

    def half_extents(self, geom: PieceGeom) -> np.ndarray:
        """Axis-aligned half extents of one primitive."""
        if geom.type == "box":
            c, s = abs(np.cos(geom.yaw)), abs(np.sin(geom.yaw))
            hx, hy, hz = geom.size[:3]
            return np.array([c * hx + s * hy, s * hx + c * hy, hz])
        if geom.type == "sphere":
            return np.full(3, geom.size[0])
        radius, half_length = geom.size[0], geom.size[1]
        return np.array([radius, radius, half_length + (radius if geom.type == "capsule" else 0.0)])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner of the piece's axis-aligned bounding box."""
        lows = [g.pos - self.half_extents(g) for g in self.geoms]
        highs = [g.pos + self.half_extents(g) for g in self.geoms]
        return np.min(lows, axis=0), np.max(highs, axis=0)

    @property
    def height(self) -> float:
        return float(self.bounds[1][2])

    @property
    def footprint_center(self) -> np.ndarray:
        """Centre of the footprint in the piece frame (xy), to centre the piece in its pocket."""
        low, high = self.bounds
        return (low[:2] + high[:2]) / 2

    @property
    def mass(self) -> float:
        return sum(g.mass for g in self.geoms)


@dataclass(frozen=True)
class Warehouse:
    """A plate of grid[0] x grid[1] pockets, one piece in each."""

    name: str
    piece: str
    center: np.ndarray
    grid: tuple[int, int]
    pitch: np.ndarray
    targets: tuple[Target, ...]

    @property
    def size(self) -> np.ndarray:
        """Footprint of the plate (x, y): the pockets plus a rim."""
        return np.array(self.grid) * self.pitch + 2 * WAREHOUSE_RIM

    def cell_centers(self) -> list[np.ndarray]:
        """Centres of the pockets (xy), numbered row by row from the robot's side."""
        return [xy for _, xy in grid_places(self.center, self.grid, self.pitch)]


def grid_places(center: np.ndarray, grid: tuple[int, int], pitch: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(row, centre xy) of grid[0] x grid[1] places `pitch` apart around `center`, numbered row by
    row from the robot's side (along x first; the row is the index along y)."""
    places = []
    for i in range(grid[0]):
        for j in range(grid[1]):
            places.append((j, center + (np.array([i, j]) - (np.array(grid) - 1) / 2) * pitch))
    return places


@dataclass(frozen=True)
class CapsSupport:
    center: np.ndarray
    size: np.ndarray
    large_cap_seat: np.ndarray
    small_cap_seat: np.ndarray
    targets: tuple[Target, ...]


@dataclass(frozen=True)
class HandPress:
    """A bench arbor press: base plate, column at the back (+x), lever reaching out at `lever_yaw`
    (degrees from world x) from the press axis."""

    center: np.ndarray
    base_size: np.ndarray
    column_height: float
    lever_length: float
    lever_yaw: float
    knob_radius: float
    ram_travel: float
    pinion_radius: float
    targets: tuple[Target, ...]

    def knob_center(self, table_top: float) -> np.ndarray:
        """Centre of the lever's knob, where the arm pushes."""
        yaw = np.radians(self.lever_yaw)
        return np.array([*(self.center + self.lever_length * np.array([np.cos(yaw), np.sin(yaw)])),
                         table_top + self.base_size[2] + self.column_height])


@dataclass(frozen=True)
class Box:
    """An open box with a slot on its floor for each of the six products (product k in slot k)."""

    center: np.ndarray
    size: np.ndarray
    wall: float
    grid: tuple[int, int]
    pitch: np.ndarray
    row_yaws_deg: tuple[float, ...]
    targets: tuple[Target, ...]

    def _slots(self) -> list[tuple[int, np.ndarray]]:
        """(row, centre) of each slot, numbered from the corner farthest from the robot, the far row
        first: the left arm lowers each shaker in beside the ones boxed before, never reaching over
        them, and the near row, beside the glasses warehouse, fills last (a large cap screwed on in
        the warehouse turns its leash through 87 mm around it: it swept a shaker boxed in the near
        row off its slot)."""
        return sorted(grid_places(self.center, self.grid, self.pitch), key=lambda place: (-place[0], -place[1][0]))

    def slot_centers(self) -> list[np.ndarray]:
        """Centres of the slots (xy, world), product k's k-th."""
        return [xy for _, xy in self._slots()]

    def slot_yaws_deg(self) -> list[float]:
        """Yaw of each slot's frame (degrees from world x): its row's."""
        return [self.row_yaws_deg[row] for row, _ in self._slots()]


@dataclass(frozen=True)
class Table:
    top_height: float
    center: np.ndarray
    size: np.ndarray
    leg_radius: float


@dataclass(frozen=True)
class PiecePlacement:
    """One piece in one warehouse cell: its body name and its initial pose (upright)."""

    body: str
    warehouse: str
    cell: int
    kind: PieceKind
    pos: np.ndarray

    @property
    def grasp_point(self) -> np.ndarray:
        """Centre of the piece's top face over its frame origin, the reference of its targets."""
        return self.pos + np.array([0.0, 0.0, self.kind.height])


@dataclass(frozen=True)
class Footprint:
    """An axis-aligned rectangle on the table top; `key` is the layout key that places it."""

    name: str
    key: str
    center: np.ndarray
    size: np.ndarray

    def overlaps(self, other: "Footprint") -> bool:
        """Whether the two share area (touching edges do not count)."""
        return bool(np.all(np.abs(self.center - other.center) < (self.size + other.size) / 2 - FOOTPRINT_TOLERANCE))

    def within(self, other: "Footprint") -> bool:
        return bool(np.all(np.abs(self.center - other.center) <= (other.size - self.size) / 2 + FOOTPRINT_TOLERANCE))

    def __str__(self) -> str:
        low, high = self.center - self.size / 2, self.center + self.size / 2
        return f"x {low[0]:.3f} to {high[0]:.3f} m, y {low[1]:.3f} to {high[1]:.3f} m"


@dataclass(frozen=True)
class Layout:
    path: Path
    table: Table
    robot_base: np.ndarray
    human_area_center: np.ndarray
    human_area_size: np.ndarray
    human_reach_over_edge: float
    pieces: dict[str, PieceKind]
    warehouses: dict[str, Warehouse]
    caps_support: CapsSupport
    hand_press: HandPress
    box: Box

    def footprints(self) -> list[Footprint]:
        """What stands on the table top: the robot's base, the warehouses and the static elements
        (the human's work area is a marked zone, not an obstacle)."""
        return [
            Footprint("the robot's base", "robot.base", self.robot_base + ROBOT_FOOTPRINT_OFFSET,
                      ROBOT_FOOTPRINT_SIZE),
            *(Footprint(f"warehouses.{w.name}", f"warehouses.{w.name}.center", w.center, w.size)
              for w in self.warehouses.values()),
            Footprint("caps_support", "caps_support.center", self.caps_support.center, self.caps_support.size[:2]),
            Footprint("hand_press", "hand_press.center", self.hand_press.center, self.hand_press.base_size[:2]),
            Footprint("box", "box.center", self.box.center, self.box.size[:2]),
        ]

    def piece_placements(self) -> list[PiecePlacement]:
        """Every piece of every warehouse, centred in its pocket on the plate."""
        placements = []
        for warehouse in self.warehouses.values():
            kind = self.pieces[warehouse.piece]
            plate_top = self.table.top_height + WAREHOUSE_PLATE_THICKNESS
            for cell, center in enumerate(warehouse.cell_centers(), start=1):
                xy = center - kind.footprint_center
                placements.append(PiecePlacement(f"{warehouse.name}_{cell}_{kind.name}", warehouse.name,
                                                 cell, kind, np.array([xy[0], xy[1], plate_top])))
        return placements


# Rim of a warehouse plate around its pockets, and the pockets' walls (m).
WAREHOUSE_RIM = 0.01
POCKET_WALL_THICKNESS = 0.004
POCKET_WALL_HEIGHT = 0.006
WAREHOUSE_PLATE_THICKNESS = 0.01
# Rounding allowed when footprints meet edge to edge (m).
FOOTPRINT_TOLERANCE = 1e-9


def _is_finite_number(value: object) -> bool:
    # TOML has nan and inf; bool is an int to Python.
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


class _Section:
    """One table of the TOML file; every accessor names the file and the key when it fails."""

    def __init__(self, path: Path, name: str, values: object) -> None:
        if not isinstance(values, dict):
            raise LayoutError(path, name, "expected a table")
        self.path, self.name, self.values = path, name, values
        # What the loader read, to refuse the rest (a typo, a table in the wrong place).
        self.read: set[str] = set()
        self.children: list[_Section] = []

    def _get(self, key: str) -> object:
        self.read.add(key)
        if key not in self.values:
            raise LayoutError(self.path, self.name or "top level", f"missing key '{key}'")
        return self.values[key]

    def _fail(self, key: str, message: str) -> LayoutError:
        return LayoutError(self.path, f"{self.name}.{key}", message)

    def _child(self, name: str, values: object) -> "_Section":
        child = _Section(self.path, name, values)
        self.children.append(child)
        return child

    def section(self, key: str) -> "_Section":
        return self._child(f"{self.name}.{key}" if self.name else key, self._get(key))

    def refuse_unknown_keys(self) -> None:
        """After loading: a key that nothing read is an error naming it and the known ones."""
        for key in self.values:
            if key not in self.read:
                raise LayoutError(self.path, f"{self.name}.{key}" if self.name else key,
                                  f"unknown key; known here: {', '.join(sorted(self.read))}")
        for child in self.children:
            child.refuse_unknown_keys()

    def number(self, key: str, positive: bool = False) -> float:
        value = self._get(key)
        if not _is_finite_number(value):
            raise self._fail(key, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self._fail(key, f"must be positive, got {value!r}")
        return float(value)

    def vector(self, key: str, length: int, positive: bool = False) -> np.ndarray:
        value = self._get(key)
        if not isinstance(value, list) or len(value) != length or not all(map(_is_finite_number, value)):
            raise self._fail(key, f"expected a list of {length} finite numbers, got {value!r}")
        if positive and min(value) <= 0:
            raise self._fail(key, f"every entry must be positive, got {value!r}")
        return np.array(value, dtype=float)

    def text(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(key)
        if not isinstance(value, str) or (choices is not None and value not in choices):
            expected = f"one of {', '.join(choices)}" if choices else "a string"
            raise self._fail(key, f"expected {expected}, got {value!r}")
        return value

    def tables(self, key: str, required: bool = True) -> list["_Section"]:
        if not required and key not in self.values:
            self.read.add(key)
            return []
        value = self._get(key)
        if not isinstance(value, list):
            raise self._fail(key, "expected a list of tables")
        return [self._child(f"{self.name}.{key}[{i}]", item) for i, item in enumerate(value)]

    def targets(self) -> tuple[Target, ...]:
        return tuple(
            Target(arm=t.text("arm", ARMS), at=t.vector("at", 3), yaw_deg=t.number("yaw"),
                   tool=t.text("tool", TOOLS) if "tool" in t.values else "tcp")
            for t in self.tables("targets", required=False)
        )


def _ring_segments(geom: _Section) -> list[PieceGeom]:
    """A ring (inner radius, outer radius, half-height) as `segments` boxes around z; each box
    reaches the outer circle, so the wall has no gaps."""
    inner, outer, half_height = geom.vector("size", 3, positive=True)
    if inner >= outer:
        raise geom._fail("size", "a ring's inner radius must be below its outer radius")
    count = int(geom.number("segments", positive=True))
    center, mass = geom.vector("pos", 3), geom.number("mass", positive=True)
    radius, half_width = (inner + outer) / 2, outer * math.tan(math.pi / count)
    segments = []
    for k in range(count):
        angle = 2 * math.pi * k / count
        pos = center + radius * np.array([math.cos(angle), math.sin(angle), 0.0])
        segments.append(PieceGeom("box", ((outer - inner) / 2, half_width, half_height), pos, mass / count, angle))
    return segments


def _piece(section: _Section, name: str) -> PieceKind:
    geoms = []
    for geom in section.tables("geoms"):
        kind = geom.text("type", (*GEOM_TYPES, RING))
        if kind == RING:
            geoms.extend(_ring_segments(geom))
            continue
        size_length = {"box": 3, "sphere": 1}.get(kind, 2)
        geoms.append(PieceGeom(kind, tuple(geom.vector("size", size_length, positive=True)),
                               geom.vector("pos", 3), geom.number("mass", positive=True)))
    if not geoms:
        raise LayoutError(section.path, f"{section.name}.geoms", "a piece needs at least one geom")
    sites, site_normals = {}, {}
    for site in section.tables("sites", required=False):
        site_name = site.text("name")
        sites[site_name] = site.vector("pos", 3)
        # The site's z axis in the piece frame: out of the face it marks (up unless given).
        normal = site.vector("normal", 3) if "normal" in site.values else np.array([0.0, 0.0, 1.0])
        if np.linalg.norm(normal) < 1e-9:
            raise LayoutError(section.path, f"{site.name}.normal", "must not be zero")
        site_normals[site_name] = normal / np.linalg.norm(normal)
    thread = None
    if "thread" in section.values:
        t = section.section("thread")
        inward = t.number("inward")
        if inward not in (1.0, -1.0):
            raise LayoutError(section.path, f"{t.name}.inward", "must be 1 or -1")
        thread = Thread(t.text("name"), t.vector("pos", 3), int(inward), t.number("pitch", positive=True),
                        t.number("turns", positive=True))
    return PieceKind(name, tuple(section.vector("rgba", 4)), tuple(geoms), sites, thread, site_normals)


def _warehouse(section: _Section, name: str, pieces: dict[str, PieceKind]) -> Warehouse:
    piece = section.text("piece")
    if piece not in pieces:
        raise LayoutError(section.path, f"{section.name}.piece", f"no piece named '{piece}' in [pieces]")
    return Warehouse(
        name=name, piece=piece, center=section.vector("center", 2), grid=_six_places(section, "a warehouse"),
        pitch=section.vector("pitch", 2, positive=True), targets=section.targets(),
    )


def _six_places(section: _Section, what: str) -> tuple[int, int]:
    """A `grid` of six places: a warehouse's cells, the box's slots (one per product, thesis §4.3)."""
    grid = section.vector("grid", 2, positive=True)
    if grid[0] * grid[1] != 6 or not all(g.is_integer() for g in grid):
        raise LayoutError(section.path, f"{section.name}.grid", f"{what} has 6 places, one per product (thesis §4.3)")
    return int(grid[0]), int(grid[1])


def load_layout(path: str | Path = DEFAULT_LAYOUT) -> Layout:
    """Read and check a layout file; any problem is a LayoutError naming the file and the key."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise LayoutError(path, "TOML", str(error)) from None
    except (OSError, UnicodeDecodeError) as error:
        raise LayoutError(path, "file", f"cannot be read ({getattr(error, 'strerror', None) or error})") from None
    root = _Section(path, "", raw)

    table = root.section("table")
    robot = root.section("robot")
    human = root.section("human_area")
    pieces_section = root.section("pieces")
    pieces = {name: _piece(pieces_section.section(name), name) for name in pieces_section.values}
    missing = [name for name in SHAKER_PIECES if name not in pieces]
    if missing:
        raise LayoutError(path, "pieces", f"missing the shaker's {', '.join(missing)}")
    warehouses_section = root.section("warehouses")
    warehouses = {name: _warehouse(warehouses_section.section(name), name, pieces)
                  for name in warehouses_section.values}
    support = root.section("caps_support")
    press = root.section("hand_press")
    box = root.section("box")
    box_grid = _six_places(box, "the box")
    layout = Layout(
        path=path,
        table=Table(table.number("top_height", positive=True), table.vector("center", 2),
                    table.vector("size", 3, positive=True), table.number("leg_radius", positive=True)),
        robot_base=robot.vector("base", 2),
        human_area_center=human.vector("center", 2),
        human_area_size=human.vector("size", 2, positive=True),
        human_reach_over_edge=human.number("reach_over_edge", positive=True),
        pieces=pieces,
        warehouses=warehouses,
        caps_support=CapsSupport(support.vector("center", 2), support.vector("size", 3, positive=True),
                                 support.vector("large_cap_seat", 2), support.vector("small_cap_seat", 2),
                                 support.targets()),
        hand_press=HandPress(press.vector("center", 2), press.vector("base_size", 3, positive=True),
                             press.number("column_height", positive=True),
                             press.number("lever_length", positive=True), press.number("lever_yaw"),
                             press.number("knob_radius", positive=True),
                             press.number("ram_travel", positive=True),
                             press.number("pinion_radius", positive=True), press.targets()),
        box=Box(box.vector("center", 2), box.vector("size", 3, positive=True),
                box.number("wall", positive=True), box_grid, box.vector("pitch", 2, positive=True),
                tuple(map(float, box.vector("row_yaws", box_grid[1]))), box.targets()),
    )
    root.refuse_unknown_keys()
    _check_sizes(layout)
    _check_footprints(layout)
    _check_targets(layout)
    return layout


def _check_sizes(layout: Layout) -> None:
    """Sizes that would give MuJoCo a geom of no or negative size."""
    table, box = layout.table, layout.box
    if table.size[2] >= table.top_height:
        raise LayoutError(layout.path, "table.size", f"the top ({table.size[2]:g} m thick) must be thinner than "
                          f"top_height ({table.top_height:g} m): the legs hold it up")
    if 2 * box.wall >= min(box.size[:2]):
        raise LayoutError(layout.path, "box.wall", f"a wall ({box.wall:g} m) must be thinner than half the box "
                          f"({min(box.size[:2]) / 2:g} m)")
    slots, inside = np.array(box.grid) * box.pitch, box.size[:2] - 2 * box.wall
    if np.any(slots > inside + FOOTPRINT_TOLERANCE):
        raise LayoutError(layout.path, "box.pitch", f"{box.grid[0]} x {box.grid[1]} slots {box.pitch[0]:g} x "
                          f"{box.pitch[1]:g} m apart ({slots[0]:.3f} x {slots[1]:.3f} m) do not fit inside the "
                          f"walls ({inside[0]:.3f} x {inside[1]:.3f} m)")


def _check_footprints(layout: Layout) -> None:
    """Everything within the table top, nothing overlapping, each piece within its pocket."""
    table = Footprint("the table top", "table", layout.table.center, layout.table.size[:2])
    footprints = layout.footprints()
    for i, footprint in enumerate(footprints):
        if not footprint.within(table):
            raise LayoutError(layout.path, footprint.key, f"{footprint.name} ({footprint}) is not within "
                              f"{table.name} ({table})")
        for other in footprints[:i]:
            if footprint.overlaps(other):
                raise LayoutError(layout.path, footprint.key, f"{footprint.name} ({footprint}) overlaps "
                                  f"{other.name} ({other})")
    for warehouse in layout.warehouses.values():
        kind = layout.pieces[warehouse.piece]
        low, high = kind.bounds
        extent, pocket = (high - low)[:2], warehouse.pitch - POCKET_WALL_THICKNESS
        if np.any(extent > pocket + FOOTPRINT_TOLERANCE):
            raise LayoutError(layout.path, f"warehouses.{warehouse.name}.pitch",
                              f"a {kind.name} ({extent[0]:.3f} x {extent[1]:.3f} m) does not fit its pocket "
                              f"({pocket[0]:.3f} x {pocket[1]:.3f} m: the pitch less a {POCKET_WALL_THICKNESS} m wall)")


def _check_targets(layout: Layout) -> None:
    """A target for every arm at every element it uses (ARM_PIECES, ARM_ELEMENTS)."""
    for arm, pieces in ARM_PIECES.items():
        for piece in pieces:
            if not any(w.piece == piece and any(t.arm == arm for t in w.targets)
                       for w in layout.warehouses.values()):
                raise LayoutError(layout.path, "warehouses", f"no warehouse of {piece} pieces has a target for "
                                  f"the {arm} arm, which picks them (thesis table 4.2)")
    for arm, elements in ARM_ELEMENTS.items():
        for element in elements:
            if not any(t.arm == arm for t in getattr(layout, element).targets):
                raise LayoutError(layout.path, f"{element}.targets",
                                  f"the {arm} arm works here and needs a target (thesis table 4.2)")
