"""The cell and a product as data: the cell file (`assets/cell/cell.toml`: table, robot, human area,
box) and a product file (`product.toml`: pieces, warehouses, fixtures, how the pieces go together,
how the product stands in the box), parsed, checked and composed into one `Layout`.

Every problem is a `LayoutError` naming the file and the key. The code knows kinds of things (a
warehouse of cells, a fixture with sites, a press fit, a thread, a tether), never one product's.
"""

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twin.errors import InputFileError
from twin.inputs import read_input, read_toml
from twin.products import CELL_FILE, product_files

ARMS = ("right", "left")
GEOM_TYPES = ("box", "cylinder", "capsule", "sphere")
# The robot's base on the table: the datasheet footprint, 0.399 m deep (x) and 0.496 m wide (y),
# centred 0.07 m behind the base origin (base_collision in assets/yumi/yumi.xml).
ROBOT_FOOTPRINT_SIZE = np.array([0.399, 0.496])
ROBOT_FOOTPRINT_OFFSET = np.array([-0.07, 0.0])
# A ring is written as one entry and built from box segments around the piece's z axis.
RING = "ring"
TOOLS = ("tcp", "vacuum")
# The frame of product k's slot of the box (`box_slot_k` in the scene).
BOX_SLOT = "box.slot"
# A warehouse cell's frame: `cell.<warehouse>` (product k's cell k there).
CELL_FRAME = "cell"
# Alignment a press fit asks by default: the child within 3 mm of the site's axis, tilted under 5°.
DEFAULT_FIT_POSITION_MM = 3.0
DEFAULT_FIT_TILT_DEG = 5.0


class LayoutError(InputFileError):
    """A cell or product file that cannot be read or lacks what the cell needs."""

    def __init__(self, path: object, element: str, message: str) -> None:
        super().__init__(path, message, element)


def nearest(name: str, known: list[str] | set[str]) -> str:
    """`(nearest: a, b)` for a mistyped name, or the known names when none is near."""
    close = difflib.get_close_matches(name, sorted(known), n=3, cutoff=0.6)
    if close:
        return f"(nearest: {', '.join(close)})"
    return f"(known: {', '.join(sorted(known))})" if known else "(there are none)"


@dataclass(frozen=True)
class Target:
    """A grasp or press pose: the tool's site (`tcp` or `vacuum`) at `at` from a reference point
    (a piece's top in a warehouse cell, a fixture's `site`, a box slot), tool pointing down."""

    arm: str
    at: np.ndarray
    yaw_deg: float
    tool: str = "tcp"
    site: str | None = None


@dataclass(frozen=True)
class PieceGeom:
    type: str
    size: tuple[float, ...]
    pos: np.ndarray
    mass: float
    yaw: float = 0.0  # rad about the piece's z (ring segments)


def half_extents(geom: "PieceGeom | FixtureGeom") -> np.ndarray:
    """Axis-aligned half extents of one primitive (a piece's ring segments are turned by their yaw)."""
    if geom.type == "box":
        yaw = getattr(geom, "yaw", 0.0)
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        hx, hy, hz = geom.size[:3]
        return np.array([c * hx + s * hy, s * hx + c * hy, hz])
    if geom.type == "sphere":
        return np.full(3, geom.size[0])
    radius, half_length = geom.size[0], geom.size[1]
    return np.array([radius, radius, half_length + (radius if geom.type == "capsule" else 0.0)])


def bounds(geoms: "tuple[PieceGeom, ...] | tuple[FixtureGeom, ...]") -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner of the axis-aligned bounding box of primitives."""
    return (np.min([g.pos - half_extents(g) for g in geoms], axis=0),
            np.max([g.pos + half_extents(g) for g in geoms], axis=0))


@dataclass(frozen=True)
class PieceKind:
    """One kind of piece: primitives in a frame at the centre of the piece's bottom face."""

    name: str
    rgba: tuple[float, float, float, float]
    geoms: tuple[PieceGeom, ...]
    sites: dict[str, np.ndarray]
    site_normals: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return bounds(self.geoms)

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
    def cells(self) -> int:
        return self.grid[0] * self.grid[1]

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
class FixtureGeom:
    """A primitive of a fixture built from primitives, in the fixture's frame on the table top."""

    name: str
    type: str
    size: tuple[float, ...]
    pos: np.ndarray
    rgba: tuple[float, float, float, float]
    friction: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Fixture:
    """A fixture standing on the table at `center`: primitives with named sites, or an MJCF file
    (`mjcf`, whose one top body is the fixture) where it has joints, springs or couplings."""

    name: str
    body: str  # its body in the scene (an MJCF fixture's top body, prefixed `<name>_`)
    center: np.ndarray
    footprint: np.ndarray
    targets: tuple[Target, ...]
    geoms: tuple[FixtureGeom, ...] = ()
    sites: dict[str, np.ndarray] = field(default_factory=dict)
    mjcf: Path | None = None
    # The sites an MJCF fixture names (read from its file), or those of `sites`.
    site_names: tuple[str, ...] = ()
    # When the sub-action that takes a product's pieces off the fixture frees it for the next
    # product: at its start (a seat, emptied as the piece is taken) or at its end (a press, worked
    # on its piece until then): `cell/resources.py`.
    freed_at: str = "start"
    # The centres of more copies of it (products built at once take whichever copy is free).
    copies: tuple[np.ndarray, ...] = ()

    @property
    def centers(self) -> tuple[np.ndarray, ...]:
        return (self.center, *self.copies)

    def body_of(self, copy: int) -> str:
        """Copy `copy`'s (1, 2, ...) body in the scene."""
        return self.body if copy == 1 else f"{fixture_copy_name(self.name, copy)}{self.body[len(self.name):]}"


def fixture_copy_name(name: str, copy: int) -> str:
    """The scene's name of copy `copy` (1, 2, ...) of a fixture: the fixture's own for the first."""
    return name if copy == 1 else f"{name}_copy{copy}"


@dataclass(frozen=True)
class Box:
    """The cell's open box: a slot on its floor for each product (product k in slot k); each row of
    slots faces `row_yaws_deg`, and `targets` are where an arm holds a product over its slot (both
    from the product)."""

    center: np.ndarray
    size: np.ndarray
    wall: float
    grid: tuple[int, int]
    pitch: np.ndarray
    row_yaws_deg: tuple[float, ...]
    targets: tuple[Target, ...]

    @property
    def slots(self) -> int:
        return self.grid[0] * self.grid[1]

    def _slots(self) -> list[tuple[int, np.ndarray]]:
        """(row, centre) of each slot, numbered from the corner farthest from the robot, the far row
        first and each next row back from where the last one ended (a serpentine): an arm lowers each
        product in beside the ones boxed before, never reaching over them, and the near row's slot
        on the far row's starting side fills last. For the shaker that slot is beside the glasses
        warehouse and the hand press: a large cap screwed on in the warehouse turns its leash through
        87 mm around it, which swept a shaker boxed there off its slot, and the left arm's elbow
        passes over it to reach the glass under the press (with a product boxed there, none of 60
        IK solutions of the suction cup's approach, from random seeds, was clear of it or of the
        next glass in its warehouse)."""
        far_row = self.grid[1] - 1

        def order(place: tuple[int, np.ndarray]) -> tuple[int, float]:
            row, xy = place
            rows_before = far_row - row
            return rows_before, -xy[0] if rows_before % 2 == 0 else xy[0]

        return sorted(grid_places(self.center, self.grid, self.pitch), key=order)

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
class PressFit:
    """`child` snaps onto `parent` at the parent's `site` when pressed with more than `force`, its
    origin within `position_m` of the site's axis and its z within `tilt_rad` of the site's."""

    child: str
    parent: str
    site: str
    force: float
    position_m: float
    tilt_rad: float


@dataclass(frozen=True)
class ThreadSpec:
    """A thread of `parent` named `name`: `pos` where the mating piece's face ends up, `inward` (+1/-1)
    the sign of the piece's z that points into the thread, `pitch` in m per turn, `turns` to screw it
    home; `child` meets it with `child_face` (its frame), its z along or against the thread's axis."""

    parent: str
    name: str
    pos: np.ndarray
    inward: int
    pitch: float
    turns: float
    child: str
    child_face: np.ndarray
    child_along: bool

    @property
    def travel(self) -> float:
        return self.pitch * self.turns

    @property
    def frame(self) -> str:
        return f"{self.parent}.{self.name}"


@dataclass(frozen=True)
class Tether:
    """A slack tendon from `source.site` to `target.site`, fixed (the source tethered to the target)
    when the two pieces are pressed together with more than `force`; it then lets the source move
    `slack` further away than where it was pressed."""

    name: str
    source: str
    source_site: str
    target: str
    target_site: str
    force: float
    slack: float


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
    path: Path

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
    """The cell (`cell_path`) with one product (`path`) composed into it."""

    path: Path
    cell_path: Path
    table: Table
    robot_base: np.ndarray
    robot_name: str
    control_substeps: int
    human_area_center: np.ndarray
    human_area_size: np.ndarray
    human_reach_over_edge: float
    pieces: dict[str, PieceKind]
    warehouses: dict[str, Warehouse]
    fixtures: dict[str, Fixture]
    box: Box
    press_fits: tuple[PressFit, ...] = ()
    threads: tuple[ThreadSpec, ...] = ()
    tethers: tuple[Tether, ...] = ()

    @property
    def fixture_copies(self) -> dict[str, int]:
        """How many copies of each fixture stand in the cell (one each unless it says)."""
        return {name: len(fixture.centers) for name, fixture in self.fixtures.items()}

    @property
    def max_products(self) -> int:
        """How many products a run can make: product k takes cell k of every warehouse and slot k
        of the box."""
        return min([w.cells for w in self.warehouses.values()] + [self.box.slots])

    def footprints(self) -> list[Footprint]:
        """What stands on the table top: the robot's base, the warehouses, the fixtures and the box
        (the human's work area is a marked zone, not an obstacle)."""
        return [
            Footprint("the robot's base", "robot.base", self.robot_base + ROBOT_FOOTPRINT_OFFSET,
                      ROBOT_FOOTPRINT_SIZE, self.cell_path),
            *(Footprint(f"warehouses.{w.name}", f"warehouses.{w.name}.center", w.center, w.size, self.path)
              for w in self.warehouses.values()),
            *(Footprint(f"fixtures.{f.name}" + (f" (copy {c})" if c > 1 else ""),
                        f"fixtures.{f.name}." + ("center" if c == 1 else f"copies[{c - 2}]"), center, f.footprint,
                        self.path)
              for f in self.fixtures.values() for c, center in enumerate(f.centers, start=1)),
            Footprint("box", "box.center", self.box.center, self.box.size[:2], self.cell_path),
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

    def frames(self) -> set[str]:
        """Every named frame a skill may work at: `cell.<warehouse>`, `<piece>.<site>`,
        `<fixture>.<site>` and the box's `box.slot`."""
        return ({f"{CELL_FRAME}.{name}" for name in self.warehouses}
                | {f"{piece}.{site}" for piece, kind in self.pieces.items() for site in kind.sites}
                | {f"{fixture.name}.{site}" for fixture in self.fixtures.values() for site in fixture.site_names}
                | {BOX_SLOT})

    def thread(self, frame: str) -> ThreadSpec | None:
        """The thread named `<piece>.<thread>`, or None."""
        return next((t for t in self.threads if t.frame == frame), None)

    def joins(self, child: str, parent: str) -> bool:
        """Whether a press fit or a tether joins piece `child` to piece `parent`."""
        return (any((f.child, f.parent) == (child, parent) for f in self.press_fits)
                or any((t.source, t.target) == (child, parent) for t in self.tethers))


# Rim of a warehouse plate around its pockets, and the pockets' walls (m).
WAREHOUSE_RIM = 0.01
POCKET_WALL_THICKNESS = 0.004
POCKET_WALL_HEIGHT = 0.006
WAREHOUSE_PLATE_THICKNESS = 0.01
# Rounding allowed when footprints meet edge to edge (m).
FOOTPRINT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Bound:
    """The closed range a number read from a file must lie in, with its unit; errors state both."""

    low: float
    high: float
    unit: str = ""

    def __str__(self) -> str:
        return f"at least {self.low:g} and at most {self.high:g}{' ' + self.unit if self.unit else ''}"

    def holds(self, value: object) -> bool:
        """Whether `value` is a finite number (not a bool: it is an int to Python) in the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        try:
            number = float(value)  # a TOML integer may have hundreds of digits
        except OverflowError:
            return False
        return math.isfinite(number) and self.low <= number <= self.high


# The ranges of what the files give. Beyond them a number is a typo, and far beyond them MuJoCo
# overflows: a table top 1e300 m high compiled to a model of infinite extent that crashed
# (a segmentation fault) on its first step.
# The floor of cell/scene.py is 6 m across: every position in the cell is on it.
CELL_HALF_EXTENT = 3.0
CELL_POSITION = Bound(-CELL_HALF_EXTENT, CELL_HALF_EXTENT, "m")
# Lengths down to 0.1 mm (a label alone is 0.1 mm thick, assets/products/shaker/product.toml).
MIN_LENGTH = 1e-4
CELL_LENGTH = Bound(MIN_LENGTH, 2 * CELL_HALF_EXTENT, "m")
CELL_HEIGHT = Bound(MIN_LENGTH, CELL_HALF_EXTENT, "m")
# A piece or a fixture is smaller than the table (1.2 m deep); its primitives' sizes (half
# extents, radii) up to 1 m, and what is placed in its frame within 1 m of its origin.
PART_SIZE = Bound(MIN_LENGTH, 1.0, "m")
PART_POSITION = Bound(-1.0, 1.0, "m")
# A piece weighs at most an arm's payload, 0.5 kg (ABB IRB 14000 datasheet, [DS] of
# assets/yumi/README.md), and at least a milligram: MuJoCo's smallest mass of a moving body is
# mjMINVAL (1e-15 kg), and a piece far lighter than a gram integrates unstably long before.
PAYLOAD_KG = 0.5
MASS = Bound(1e-6, PAYLOAD_KG, "kg")
# A ring of 3 segments is a triangle; beyond 256 a "ring" is a typo, not a shape (and memory).
RING_SEGMENTS = Bound(3, 256, "segments")
# Places along one side of a warehouse or the box: one product per place, so a run's count.
GRID_PLACES = Bound(1, 100, "places")
# A control period from one physics step (2 ms) to 50 (100 ms, 10 Hz: slower than any robot
# controller streams references).
CONTROL_SUBSTEPS = Bound(1, 50, "physics steps")
ANGLE = Bound(-360.0, 360.0, "degrees")
# A snap fit or a strap of a hand-held product takes tens of newtons; a kilonewton is beyond what
# an arm or a person presses in this cell.
FORCE = Bound(0.01, 1000.0, "N")
# ISO 261 metric threads run from 0.25 mm (M1) to 6 mm (M64 coarse) per turn; a bottle's up to ~1 cm.
THREAD_PITCH = Bound(1e-4, 0.01, "m per turn")
THREAD_TURNS = Bound(0.05, 100.0, "turns")
FIT_POSITION_MM = Bound(0.01, 100.0, "mm")
FIT_TILT_DEG = Bound(0.01, 90.0, "degrees")
# MuJoCo's smallest friction coefficient is mjMINMU (1e-5, mjmodel.h); rubber on dry plastic is
# below 2, so 10 is a typo.
FRICTION = Bound(1e-5, 10.0)
UNIT_INTERVAL = Bound(0.0, 1.0)
DIRECTION = Bound(-1.0, 1.0)
INWARD = Bound(-1.0, 1.0)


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

    def has(self, key: str) -> bool:
        """Whether an optional key is given (it then counts as read)."""
        self.read.add(key)
        return key in self.values

    def fail(self, key: str, message: str) -> LayoutError:
        return LayoutError(self.path, f"{self.name}.{key}" if self.name else key, message)

    def _child(self, name: str, values: object) -> "_Section":
        child = _Section(self.path, name, values)
        self.children.append(child)
        return child

    def section(self, key: str, required: bool = True) -> "_Section":
        if not required and not self.has(key):
            return self._child(f"{self.name}.{key}" if self.name else key, {})
        return self._child(f"{self.name}.{key}" if self.name else key, self._get(key))

    def refuse_unknown_keys(self) -> None:
        """After loading: a key that nothing read is an error naming it and the known ones."""
        for key in self.values:
            if key not in self.read:
                raise LayoutError(self.path, f"{self.name}.{key}" if self.name else key,
                                  f"unknown key; known here: {', '.join(sorted(self.read))}")
        for child in self.children:
            child.refuse_unknown_keys()

    def number(self, key: str, bound: Bound, default: float | None = None) -> float:
        """A finite number in `bound` (`default` where the key is absent and a default is given)."""
        if default is not None and not self.has(key):
            return default
        value = self._get(key)
        if not bound.holds(value):
            raise self.fail(key, f"expected a finite number, {bound}, got {value!r}")
        return float(value)

    def integer(self, key: str, bound: Bound) -> int:
        """A whole number in `bound` (TOML's 3.0 counts: a float that is whole)."""
        value = self._get(key)
        if not bound.holds(value) or not float(value).is_integer():
            raise self.fail(key, f"expected a whole number of {bound.unit}, {bound.low:g} or more and at most "
                                 f"{bound.high:g}, got {value!r}")
        return int(value)

    def vector(self, key: str, length: int, bound: Bound) -> np.ndarray:
        """A list of `length` finite numbers, each in `bound`."""
        value = self._get(key)
        if not isinstance(value, list) or len(value) != length or not all(map(bound.holds, value)):
            raise self.fail(key, f"expected a list of {length} finite numbers, each {bound}, got {value!r}")
        return np.array(value, dtype=float)

    def vectors(self, key: str, length: int, bound: Bound) -> tuple[np.ndarray, ...]:
        """A non-empty list of lists of `length` finite numbers, each in `bound`."""
        value = self._get(key)
        if (not isinstance(value, list) or not value
                or not all(isinstance(v, list) and len(v) == length and all(map(bound.holds, v)) for v in value)):
            raise self.fail(key, f"expected a list of lists of {length} finite numbers, each {bound}, got {value!r}")
        return tuple(np.array(v, dtype=float) for v in value)

    def text(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(key)
        if not isinstance(value, str) or not value or (choices is not None and value not in choices):
            expected = f"one of {', '.join(choices)}" if choices else "a non-empty string"
            raise self.fail(key, f"expected {expected}, got {value!r}")
        return value

    def flag(self, key: str) -> bool:
        value = self._get(key)
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {value!r}")
        return value

    def grid(self, key: str) -> tuple[int, int]:
        """A grid of places (along x, along y): two positive whole numbers."""
        value = self._get(key)
        if (not isinstance(value, list) or len(value) != 2 or not all(map(GRID_PLACES.holds, value))
                or not all(float(v).is_integer() for v in value)):
            raise self.fail(key, f"expected two positive whole numbers of places, {GRID_PLACES.low:g} or more and "
                                 f"at most {GRID_PLACES.high:g} each, got {value!r}")
        return int(value[0]), int(value[1])

    def tables(self, key: str, required: bool = True) -> list["_Section"]:
        if not required and not self.has(key):
            return []
        value = self._get(key)
        if not isinstance(value, list):
            raise self.fail(key, "expected a list of tables")
        return [self._child(f"{self.name}.{key}[{i}]" if self.name else f"{key}[{i}]", item)
                for i, item in enumerate(value)]

    def targets(self, sites: tuple[str, ...] | None = None) -> tuple[Target, ...]:
        """The `targets` list; with `sites`, each names one of them (a fixture's)."""
        targets = []
        for t in self.tables("targets", required=False):
            site = None
            if sites is not None:
                site = t.text("site")
                if site not in sites:
                    raise t.fail("site", f"no site '{site}' on this fixture {nearest(site, set(sites))}")
            at = t.vector("at", 3, PART_POSITION) if t.has("at") or sites is None else np.zeros(3)
            targets.append(Target(arm=t.text("arm", ARMS), at=at, yaw_deg=t.number("yaw", ANGLE),
                                  tool=t.text("tool", TOOLS) if t.has("tool") else "tcp", site=site))
        return tuple(targets)

    def rgba(self) -> tuple[float, float, float, float]:
        """Red, green, blue and alpha, each 0 to 1."""
        return tuple(self.vector("rgba", 4, UNIT_INTERVAL))




def _ring_segments(geom: _Section) -> list[PieceGeom]:
    """A ring (inner radius, outer radius, half-height) as `segments` boxes around z; each box
    reaches the outer circle, so the wall has no gaps."""
    inner, outer, half_height = geom.vector("size", 3, PART_SIZE)
    if inner >= outer:
        raise geom.fail("size", "a ring's inner radius must be below its outer radius")
    count = geom.integer("segments", RING_SEGMENTS)
    center, mass = geom.vector("pos", 3, PART_POSITION), geom.number("mass", MASS)
    radius, half_width = (inner + outer) / 2, outer * math.tan(math.pi / count)
    segments = []
    for k in range(count):
        angle = 2 * math.pi * k / count
        pos = center + radius * np.array([math.cos(angle), math.sin(angle), 0.0])
        segments.append(PieceGeom("box", ((outer - inner) / 2, half_width, half_height), pos, mass / count, angle))
    return segments


def _size(geom: _Section, kind: str) -> tuple[float, ...]:
    return tuple(geom.vector("size", {"box": 3, "sphere": 1}.get(kind, 2), PART_SIZE))


def _piece(section: _Section, name: str) -> PieceKind:
    geoms = []
    for geom in section.tables("geoms"):
        kind = geom.text("type", (*GEOM_TYPES, RING))
        if kind == RING:
            geoms.extend(_ring_segments(geom))
            continue
        geoms.append(PieceGeom(kind, _size(geom, kind), geom.vector("pos", 3, PART_POSITION),
                               geom.number("mass", MASS)))
    if not geoms:
        raise LayoutError(section.path, f"{section.name}.geoms", "a piece needs at least one geom")
    total = sum(g.mass for g in geoms)
    if total > PAYLOAD_KG:
        raise section.fail("geoms", f"the piece weighs {total:g} kg, more than an arm's {PAYLOAD_KG:g} kg payload")
    sites, site_normals = {}, {}
    for site in section.tables("sites", required=False):
        site_name = _name(site, "name")
        if site_name in sites:
            raise site.fail("name", f"a second site named '{site_name}' on this piece")
        sites[site_name] = site.vector("pos", 3, PART_POSITION)
        # The site's z axis in the piece frame: out of the face it marks (up unless given).
        normal = site.vector("normal", 3, DIRECTION) if site.has("normal") else np.array([0.0, 0.0, 1.0])
        # Shorter than this its direction is rounding (the unit vector is divided by it).
        if np.linalg.norm(normal) < 1e-3:
            raise site.fail("normal", f"must be a direction, at least 0.001 long, got {normal.tolist()}")
        site_normals[site_name] = normal / np.linalg.norm(normal)
    return PieceKind(name, section.rgba(), tuple(geoms), sites, site_normals)


def _name(section: _Section, key: str) -> str:
    """A name that becomes part of MuJoCo names: letters, digits and underscores."""
    value = section.text(key)
    _check_name(section, key, value)
    return value


def _is_name(value: str) -> bool:
    return value.replace("_", "").isalnum() and value.isascii()


def _check_name(section: _Section, key: str, value: str) -> None:
    if not _is_name(value):
        raise section.fail(key, f"'{value}': a name is letters, digits and underscores (it names MuJoCo elements)")


def _warehouse(section: _Section, name: str, pieces: dict[str, PieceKind]) -> Warehouse:
    piece = section.text("piece")
    if piece not in pieces:
        raise section.fail("piece", f"no piece named '{piece}' in [pieces] {nearest(piece, set(pieces))}")
    return Warehouse(name=name, piece=piece, center=section.vector("center", 2, CELL_POSITION),
                     grid=section.grid("grid"), pitch=section.vector("pitch", 2, CELL_LENGTH),
                     targets=section.targets())


# A fixture's `freed_at`: the default first.
FREED_AT = ("start", "end")


def _fixture(section: _Section, name: str, folder: Path) -> Fixture:
    center = section.vector("center", 2, CELL_POSITION)
    freed_at = section.text("freed_at", FREED_AT) if section.has("freed_at") else FREED_AT[0]
    copies = section.vectors("copies", 2, CELL_POSITION) if section.has("copies") else ()
    if section.has("mjcf"):
        mjcf = folder / section.text("mjcf")
        top, site_names = _read_mjcf(section, mjcf)
        return Fixture(name, f"{name}_{top}", center, section.vector("footprint", 2, CELL_LENGTH),
                       section.targets(site_names), mjcf=mjcf, site_names=site_names, freed_at=freed_at,
                       copies=copies)
    geoms = []
    for index, geom in enumerate(section.tables("geoms")):
        kind = geom.text("type", GEOM_TYPES)
        geom_name = _name(geom, "name") if geom.has("name") else str(index)
        if geom_name in (g.name for g in geoms):
            raise geom.fail("name", f"a second geom named '{geom_name}' on this fixture")
        friction = tuple(geom.vector("friction", 3, FRICTION)) if geom.has("friction") else None
        geoms.append(FixtureGeom(geom_name, kind, _size(geom, kind), geom.vector("pos", 3, PART_POSITION),
                                 geom.rgba(), friction))
    if not geoms:
        raise section.fail("geoms", "a fixture needs at least one geom (or an `mjcf` file)")
    sites = {}
    for site in section.tables("sites", required=False):
        site_name = _name(site, "name")
        if site_name in sites:
            raise site.fail("name", f"a second site named '{site_name}' on this fixture")
        sites[site_name] = site.vector("pos", 3, PART_POSITION)
    low, high = bounds(tuple(geoms))
    # What stands on the table: the extent of its primitives unless given.
    footprint = section.vector("footprint", 2, CELL_LENGTH) if section.has("footprint") else (high - low)[:2]
    return Fixture(name, name, center, footprint, section.targets(tuple(sites)), tuple(geoms), sites,
                   site_names=tuple(sites), freed_at=freed_at, copies=copies)


def top_bodies(spec: "object") -> list:
    """The bodies directly under an MjSpec's worldbody."""
    return [body for body in spec.bodies if body.parent is not None and body.parent.name == "world"]


# What a fixture's MJCF file may not do: pull in another file (an <include>, a <model> asset: unchecked
# by what follows), load a plugin (<extension>), or declare a DOCTYPE (entities: a file's contents
# or a billion laughs).
MJCF_REFUSED_ELEMENTS = ("include", "model", "extension")
# Attributes that name files (mesh, texture, hfield, skin: `file`, `fileright`, ...) or folders of
# them (compiler: meshdir, texturedir, assetdir): within the product's folder.
MJCF_DIR_ATTRIBUTES = ("meshdir", "texturedir", "assetdir")
# Every other number in the file (stiffness, damping, gains, masses...): finite and below 1e6 in SI
# units, far above any bench fixture's; MuJoCo's arithmetic overflows on the likes of 1e300.
MJCF_NUMBER = Bound(-1e6, 1e6)
# Attributes that place or size geometry, bounded as a product file's primitives are.
MJCF_GEOMETRY_ATTRIBUTES = ("pos", "size", "fromto")
# Attributes that hold names, never numbers (a site may be called 1).
MJCF_NAME_ATTRIBUTES = ("name", "class", "childclass", "model")


def _check_mjcf_file(section: _Section, path: Path) -> None:
    """Refuse, before MuJoCo reads it, an MJCF fixture file that declares a DOCTYPE, includes a file,
    names a file outside its folder or holds a number beyond its bound."""
    from lxml import etree

    # No entities, no DTD, no network (the project's rule for XML).
    parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True, dtd_validation=False,
                             huge_tree=False, remove_comments=True)
    data = read_input(path, lambda message: section.fail("mjcf", f"{path}: {message}"))
    try:
        tree = etree.fromstring(data, parser).getroottree()
    except etree.XMLSyntaxError as error:
        raise section.fail("mjcf", f"{path}: not readable XML: {error}") from None
    if tree.docinfo.doctype:
        raise section.fail("mjcf", f"{path}: a fixture's file declares no DOCTYPE (its entities are not read)")
    folder = path.parent.resolve()
    for element in tree.iter(tag=etree.Element):
        where = f"{path}: line {element.sourceline}: <{element.tag}>"
        if element.tag in MJCF_REFUSED_ELEMENTS:
            raise section.fail("mjcf", f"{where}: a fixture is one file of plain MJCF; <{element.tag}> is not read")
        for attribute, value in element.attrib.items():
            if attribute.startswith("file") or attribute in MJCF_DIR_ATTRIBUTES:
                if Path(value).is_absolute() or not (folder / value).resolve().is_relative_to(folder):
                    raise section.fail("mjcf", f"{where} {attribute}='{value}': a file of a fixture is in its "
                                               f"product's folder ({folder})")
                continue
            if attribute in MJCF_NAME_ATTRIBUTES:
                continue
            _check_mjcf_numbers(section, f"{where} {attribute}", value,
                                PART_POSITION if attribute in MJCF_GEOMETRY_ATTRIBUTES else MJCF_NUMBER)


def _check_mjcf_numbers(section: _Section, where: str, value: str, bound: Bound) -> None:
    """Each number of an attribute (those whose every word reads as one) within `bound`."""
    try:
        numbers = [float(word) for word in value.split()]
    except ValueError:
        return  # words: a name, a type, a keyword
    if not all(map(bound.holds, numbers)):
        raise section.fail("mjcf", f"{where}='{value}': expected finite numbers, each {bound}")


def _read_mjcf(section: _Section, path: Path) -> tuple[str, tuple[str, ...]]:
    """The top body and the sites of an MJCF fixture, checked (_check_mjcf_file), then read with
    MuJoCo's parser; it has exactly one body under <worldbody>, named, and its sites' names are
    names (each is the frame `<fixture>.<site>`)."""
    import mujoco

    if not path.is_file():
        raise section.fail("mjcf", f"{path}: MuJoCo cannot read it: no such file")
    _check_mjcf_file(section, path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except (ValueError, OSError) as error:
        reason = str(error).removeprefix("Error: ").splitlines()[0]
        raise section.fail("mjcf", f"{path}: MuJoCo cannot read it: {reason}") from None
    tops = top_bodies(spec)
    if len(tops) != 1 or not tops[0].name:
        raise section.fail("mjcf", f"{path}: a fixture's file has exactly one named body under <worldbody> "
                                   f"(the fixture), found {len(tops)}")
    sites = tuple(site.name for site in spec.sites if site.name)
    for name in (tops[0].name, *sites):
        if not _is_name(name):
            raise section.fail("mjcf", f"{path}: '{name}': a name is letters, digits and underscores (it names "
                                       "the fixture's frames)")
    return tops[0].name, sites


def _press_fit(section: _Section, pieces: dict[str, PieceKind]) -> PressFit:
    child, parent = (_piece_name(section, key, pieces) for key in ("child", "parent"))
    site = section.text("site")
    if site not in pieces[parent].sites:
        raise section.fail("site", f"no site '{site}' on the {parent} {nearest(site, set(pieces[parent].sites))}")
    return PressFit(child, parent, site, section.number("force", FORCE),
                    section.number("position_mm", FIT_POSITION_MM, default=DEFAULT_FIT_POSITION_MM) * 1e-3,
                    np.radians(section.number("tilt_deg", FIT_TILT_DEG, default=DEFAULT_FIT_TILT_DEG)))


def _piece_name(section: _Section, key: str, pieces: dict[str, PieceKind]) -> str:
    name = section.text(key)
    if name not in pieces:
        raise section.fail(key, f"no piece named '{name}' in [pieces] {nearest(name, set(pieces))}")
    return name


def _thread(section: _Section, pieces: dict[str, PieceKind]) -> ThreadSpec:
    parent = _piece_name(section, "parent", pieces)
    inward = section.number("inward", INWARD)
    if inward not in (1.0, -1.0):
        raise section.fail("inward", "must be 1 or -1")
    return ThreadSpec(parent, _name(section, "name"), section.vector("pos", 3, PART_POSITION), int(inward),
                      section.number("pitch", THREAD_PITCH), section.number("turns", THREAD_TURNS),
                      _piece_name(section, "child", pieces), section.vector("child_face", 3, PART_POSITION),
                      section.flag("child_along"))


def _piece_site(section: _Section, key: str, pieces: dict[str, PieceKind]) -> tuple[str, str]:
    """`piece.site` of a tether's end, both checked."""
    text = section.text(key)
    piece, _, site = text.partition(".")
    if piece not in pieces:
        raise section.fail(key, f"no piece named '{piece}' in [pieces] {nearest(piece, set(pieces))}")
    if site not in pieces[piece].sites:
        raise section.fail(key, f"no site '{site}' on the {piece} {nearest(site, set(pieces[piece].sites))}")
    return piece, site


def _tether(section: _Section, pieces: dict[str, PieceKind]) -> Tether:
    source, source_site = _piece_site(section, "from", pieces)
    target, target_site = _piece_site(section, "to", pieces)
    return Tether(_name(section, "name"), source, source_site, target, target_site,
                  section.number("force", FORCE), section.number("slack", CELL_LENGTH))


def load_layout(product_file: str | Path, cell_file: str | Path = CELL_FILE) -> Layout:
    """Read and check the cell file and a product file, composed into one layout; any problem is a
    LayoutError naming the file and the key."""
    product_path, cell_path = Path(product_file), Path(cell_file)
    cell, product = (_Section(path, "", read_toml(path, lambda message: LayoutError(path, "file", message),
                                                  what="product or cell file"))
                     for path in (cell_path, product_path))

    table, robot, human, cell_box = (cell.section(key) for key in ("table", "robot", "human_area", "box"))
    pieces_section = product.section("pieces")
    pieces = {}
    for name in pieces_section.values:
        _check_name(pieces_section, name, name)
        pieces[name] = _piece(pieces_section.section(name), name)
    if not pieces:
        raise LayoutError(product_path, "pieces", "a product has at least one piece")
    warehouses_section = product.section("warehouses")
    warehouses = {}
    for name in warehouses_section.values:
        _check_name(warehouses_section, name, name)
        warehouses[name] = _warehouse(warehouses_section.section(name), name, pieces)
    if not warehouses:
        raise LayoutError(product_path, "warehouses", "a product takes its pieces from at least one warehouse")
    fixtures_section = product.section("fixtures", required=False)
    fixtures = {}
    for name in fixtures_section.values:
        _check_name(fixtures_section, name, name)
        if name in warehouses or name in pieces or name in ("box", CELL_FRAME):
            raise LayoutError(product_path, f"fixtures.{name}", "a fixture's name must differ from every piece, "
                                                                "warehouse, `box` and `cell` (its frames are named by it)")
        fixtures[name] = _fixture(fixtures_section.section(name), name, product_path.parent)
    box_use = product.section("box", required=False)
    box_grid = cell_box.grid("grid")
    row_yaws = (tuple(map(float, box_use.vector("row_yaws", box_grid[1], ANGLE))) if box_use.has("row_yaws")
                else (0.0,) * box_grid[1])
    robot_name = robot.text("name")
    _check_name(robot, "name", robot_name)
    layout = Layout(
        path=product_path, cell_path=cell_path,
        table=Table(table.number("top_height", CELL_HEIGHT), table.vector("center", 2, CELL_POSITION),
                    table.vector("size", 3, CELL_LENGTH), table.number("leg_radius", PART_SIZE)),
        robot_base=robot.vector("base", 2, CELL_POSITION), robot_name=robot_name,
        control_substeps=cell.section("control").integer("substeps", CONTROL_SUBSTEPS),
        human_area_center=human.vector("center", 2, CELL_POSITION),
        human_area_size=human.vector("size", 2, CELL_LENGTH),
        human_reach_over_edge=human.number("reach_over_edge", CELL_LENGTH),
        pieces=pieces, warehouses=warehouses, fixtures=fixtures,
        box=Box(cell_box.vector("center", 2, CELL_POSITION), cell_box.vector("size", 3, CELL_LENGTH),
                cell_box.number("wall", PART_SIZE), box_grid, cell_box.vector("pitch", 2, CELL_LENGTH),
                row_yaws, box_use.targets()),
        press_fits=tuple(_press_fit(s, pieces) for s in product.tables("press_fits", required=False)),
        threads=tuple(_thread(s, pieces) for s in product.tables("threads", required=False)),
        tethers=tuple(_tether(s, pieces) for s in product.tables("tethers", required=False)),
    )
    cell.refuse_unknown_keys()
    product.refuse_unknown_keys()
    _check_sizes(layout)
    _check_footprints(layout)
    _check_attachment_names(layout)
    return layout


def _check_sizes(layout: Layout) -> None:
    """Sizes that would give MuJoCo a geom of no or negative size."""
    table, box = layout.table, layout.box
    if table.size[2] >= table.top_height:
        raise LayoutError(layout.cell_path, "table.size", f"the top ({table.size[2]:g} m thick) must be thinner than "
                          f"top_height ({table.top_height:g} m): the legs hold it up")
    if 2 * box.wall >= min(box.size[:2]):
        raise LayoutError(layout.cell_path, "box.wall", f"a wall ({box.wall:g} m) must be thinner than half the "
                          f"box ({min(box.size[:2]) / 2:g} m)")
    slots, inside = np.array(box.grid) * box.pitch, box.size[:2] - 2 * box.wall
    if np.any(slots > inside + FOOTPRINT_TOLERANCE):
        raise LayoutError(layout.cell_path, "box.pitch", f"{box.grid[0]} x {box.grid[1]} slots {box.pitch[0]:g} x "
                          f"{box.pitch[1]:g} m apart ({slots[0]:.3f} x {slots[1]:.3f} m) do not fit inside the "
                          f"walls ({inside[0]:.3f} x {inside[1]:.3f} m)")


def _check_footprints(layout: Layout) -> None:
    """Everything within the table top, nothing overlapping, each piece within its pocket."""
    table = Footprint("the table top", "table", layout.table.center, layout.table.size[:2], layout.cell_path)
    footprints = layout.footprints()
    for i, footprint in enumerate(footprints):
        if not footprint.within(table):
            raise LayoutError(footprint.path, footprint.key, f"{footprint.name} ({footprint}) is not within "
                              f"{table.name} ({table})")
        for other in footprints[:i]:
            if footprint.overlaps(other):
                raise LayoutError(footprint.path, footprint.key, f"{footprint.name} ({footprint}) overlaps "
                                  f"{other.name} ({other})")
    for warehouse in layout.warehouses.values():
        kind = layout.pieces[warehouse.piece]
        low, high = kind.bounds
        extent, pocket = (high - low)[:2], warehouse.pitch - POCKET_WALL_THICKNESS
        if np.any(extent > pocket + FOOTPRINT_TOLERANCE):
            raise LayoutError(layout.path, f"warehouses.{warehouse.name}.pitch",
                              f"a {kind.name} ({extent[0]:.3f} x {extent[1]:.3f} m) does not fit its pocket "
                              f"({pocket[0]:.3f} x {pocket[1]:.3f} m: the pitch less a {POCKET_WALL_THICKNESS} m wall)")


def _check_attachment_names(layout: Layout) -> None:
    """Each thread a frame of its own, each pair of pieces one attachment, each tether one name."""
    frames = [t.frame for t in layout.threads]
    for index, thread in enumerate(layout.threads):
        if frames.index(thread.frame) != index:
            raise LayoutError(layout.path, f"threads[{index}].name", f"a second thread named {thread.frame}")
    pairs = [(f.child, f.parent) for f in layout.press_fits] + [(t.source, t.target) for t in layout.tethers]
    for index, pair in enumerate(pairs):
        if pair[0] == pair[1] or pairs.index(pair) != index:
            key = f"press_fits[{index}]" if index < len(layout.press_fits) else \
                f"tethers[{index - len(layout.press_fits)}]"
            raise LayoutError(layout.path, key, f"{pair[0]} to {pair[1]}: a piece is joined to another piece once, "
                                                "and never to itself")
    names = [t.name for t in layout.tethers]
    for index, name in enumerate(names):
        if names.index(name) != index:
            raise LayoutError(layout.path, f"tethers[{index}].name", f"a second tether named '{name}'")


def default_layout() -> Layout:
    """The default product in the cell."""
    return load_layout(product_files().layout)
