"""Sub-actions as data (`assets/skills/*.toml`): what each one leaves in the cell, and how each arm
does it, as a list of skill primitives run by one interpreter (`cell/skills.py`).

A product is a new data file, not new code. Places are named frames of the scene (MuJoCo sites):
`element.site` for a static element (`caps_support.small_cap_seat`), `piece.site` for a site on a
piece of the product being built (`large_cap.cup`), and `cell.<warehouse>` for the product's own
pocket of a warehouse (product k uses cell k, thesis §4.3).
"""

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from twin.errors import InputFileError

DEFAULT_SKILLS = Path(__file__).resolve().parents[1] / "assets" / "skills" / "shaker.toml"

# Each primitive with its required and optional keys (beyond `do`).
PRIMITIVES: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "finger_pick": (frozenset({"piece"}), frozenset({"grasp_height", "yaw", "offset", "lift", "from"})),
    "vacuum_pick": (frozenset({"piece"}), frozenset({"at", "offset", "pull", "lift", "from"})),
    "release": (frozenset(), frozenset({"retreat"})),
    "acc_set": (frozenset({"fraction"}), frozenset()),
    "place": (frozenset({"piece", "at"}), frozenset({"yaw", "release_height", "by", "height", "flipped",
                                                     "approach", "settle_above", "frame_yaw"})),
    "press": (frozenset({"at", "force", "attaches"}), frozenset({"tool", "offset"})),
    "screw": (frozenset({"piece", "thread"}), frozenset()),
    "present": (frozenset({"piece", "at"}), frozenset({"flipped"})),
    # Bimanual hand-offs: hold still until the other arm has attached a pair, taken the piece in
    # this hand, let go of it, held a piece out, or finished its steps.
    "wait_for": (frozenset(), frozenset({"attached", "held_by", "released_by", "idle", "presented_by"})),
}
NUMERIC_KEYS = frozenset({"force", "grasp_height", "yaw", "release_height", "height", "offset", "pull",
                          "approach", "fraction", "lift", "settle_above", "frame_yaw"})
POSITIVE_KEYS = frozenset({"force", "fraction", "lift", "approach"})
RESULT_KEYS = frozenset({"piece", "at", "height", "attached_to", "screwed_on", "yaw", "flipped", "position_mm",
                         "tilt_deg"})
DEFAULT_POSITION_TOLERANCE_MM = 3.0
DEFAULT_TILT_TOLERANCE_DEG = 5.0


class SkillsError(InputFileError):
    """A sub-action file that cannot be read or is inconsistent."""


@dataclass(frozen=True)
class Step:
    """One primitive with its arguments, as written in the file."""

    primitive: str
    args: dict[str, object]


@dataclass(frozen=True)
class PieceResult:
    """Where a piece ends after the sub-action, and what it is attached or screwed to."""

    piece: str
    at: str | None = None
    height: float = 0.0
    yaw_deg: float | None = None
    attached_to: str | None = None
    screwed_on: str | None = None
    # Tolerances of this result where they differ from the file's [checks] (None: those).
    position_mm: float | None = None
    tilt_deg: float | None = None
    flipped: bool = False


@dataclass(frozen=True)
class SubAction:
    """One sub-action of table 4.1: its result in the cell and, per arm that can do it, its steps."""

    name: str
    results: tuple[PieceResult, ...]
    arms: dict[str, tuple[Step, ...]] = field(default_factory=dict)

    @property
    def pieces(self) -> tuple[str, ...]:
        """The pieces the sub-action moves, attaches or screws (the ones the robot may touch)."""
        return tuple(dict.fromkeys(r.piece for r in self.results))


@dataclass(frozen=True)
class SkillBook:
    """Every sub-action of one product, with the tolerances of its success checks."""

    source: Path
    sub_actions: dict[str, SubAction]
    position_tolerance_mm: float
    tilt_tolerance_deg: float

    def sub_action(self, name: str) -> SubAction:
        if name not in self.sub_actions:
            raise SkillsError(self.source, "no such sub-action in the skills file", f"[{name}]")
        return self.sub_actions[name]

    def robot_runs(self) -> list[tuple[str, tuple[str, ...]]]:
        """(sub-action, arms) of every robot execution: one per arm, a bimanual one as both together."""
        return [(name, tuple(sub.arms)) for name, sub in self.sub_actions.items() if sub.arms]


def _check_keys(path: Path, element: str, table: dict, required: frozenset[str],
                optional: frozenset[str]) -> None:
    missing = sorted(required - set(table))
    if missing:
        raise SkillsError(path, f"missing key '{missing[0]}'", element)
    unknown = sorted(set(table) - required - optional)
    if unknown:
        known = ", ".join(sorted(required | optional))
        raise SkillsError(path, f"unknown key '{unknown[0]}' (known: {known})", element)


def _number(path: Path, element: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SkillsError(path, f"'{key}' must be a finite number, got {value!r}", element)
    return float(value)


def _step(path: Path, element: str, raw: object) -> Step:
    if not isinstance(raw, dict) or not isinstance(raw.get("do"), str):
        raise SkillsError(path, "a step is a table with `do = \"<primitive>\"`", element)
    primitive = raw["do"]
    if primitive not in PRIMITIVES:
        raise SkillsError(path, f"unknown primitive '{primitive}' (known: {', '.join(PRIMITIVES)})", element)
    args = {key: value for key, value in raw.items() if key != "do"}
    required, optional = PRIMITIVES[primitive]
    _check_keys(path, f"{element} {primitive}", args, required, optional)
    if {"yaw", "frame_yaw"} <= set(args):
        raise SkillsError(path, "give 'yaw' (from world x) or 'frame_yaw' (from the frame's x), not both",
                          f"{element} {primitive}")
    if primitive == "wait_for" and len(args) != 1:
        raise SkillsError(path, "wait_for takes one of attached, held_by, released_by, idle, presented_by",
                          f"{element} {primitive}")
    # Numbers (vacuum_pick's `offset` is an (x, y) pair; its `lift` a flag).
    numeric = NUMERIC_KEYS - ({"offset", "lift"} if primitive == "vacuum_pick" else set())
    if "retreat" in args:
        retreat = args["retreat"]
        if (not isinstance(retreat, list) or len(retreat) != 3
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in retreat)):
            raise SkillsError(path, f"'retreat' must be 3 numbers (m), got {retreat!r}", f"{element} {primitive}")
    for key in numeric & set(args):
        args[key] = _number(path, f"{element} {primitive}", key, args[key])
    for key in POSITIVE_KEYS & numeric & set(args):
        if args[key] <= 0:
            raise SkillsError(path, f"'{key}' must be positive, got {args[key]}", f"{element} {primitive}")
    for key in ("lift", "flipped") if primitive != "finger_pick" else ("flipped",):
        if key in args and not isinstance(args[key], bool):
            raise SkillsError(path, f"'{key}' must be true or false, got {args[key]!r}", f"{element} {primitive}")
    if primitive == "acc_set" and args["fraction"] > 1:
        raise SkillsError(path, f"'fraction' is at most 1 (the arm's limits), got {args['fraction']}",
                          f"{element} {primitive}")
    return Step(primitive, args)


def _result(path: Path, element: str, raw: object) -> PieceResult:
    if not isinstance(raw, dict):
        raise SkillsError(path, "a result is a table with `piece = \"<name>\"`", element)
    _check_keys(path, element, raw, frozenset({"piece"}), RESULT_KEYS - {"piece"})
    if not any(key in raw for key in ("at", "attached_to", "screwed_on")):
        raise SkillsError(path, "a result needs `at`, `attached_to` or `screwed_on`", element)
    yaw = _number(path, element, "yaw", raw["yaw"]) if "yaw" in raw else None
    height = _number(path, element, "height", raw.get("height", 0.0))
    position, tilt = (_number(path, element, key, raw[key]) if key in raw else None
                      for key in ("position_mm", "tilt_deg"))
    flipped = raw.get("flipped", False)
    if not isinstance(flipped, bool):
        raise SkillsError(path, f"'flipped' must be true or false, got {flipped!r}", element)
    return PieceResult(str(raw["piece"]), raw.get("at"), height, yaw, raw.get("attached_to"),
                       raw.get("screwed_on"), position, tilt, flipped)


def load_skills(path: str | Path = DEFAULT_SKILLS, arms: tuple[str, ...] = ("YuMiR", "YuMiL")) -> SkillBook:
    """Read a skills file; every problem is one SkillsError naming the file and the sub-action."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise SkillsError(path, f"not valid TOML: {error}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SkillsError(path, f"cannot be read ({getattr(error, 'strerror', None) or error})") from None
    checks = raw.pop("checks", {})
    if not isinstance(checks, dict):
        raise SkillsError(path, "expected a table", "[checks]")
    _check_keys(path, "[checks]", checks, frozenset(), frozenset({"position_mm", "tilt_deg"}))
    sub_actions = {}
    for name, table in raw.items():
        element = f"[{name}]"
        if not isinstance(table, dict) or "result" not in table:
            raise SkillsError(path, "a sub-action needs `result = [...]`", element)
        unknown = sorted(set(table) - {"result"} - set(arms))
        if unknown:
            raise SkillsError(path, f"unknown key '{unknown[0]}' (a result, or the steps of an arm: "
                                    f"{', '.join(arms)})", element)
        if not isinstance(table["result"], list) or not table["result"]:
            raise SkillsError(path, "`result` must be a non-empty list", element)
        results = tuple(_result(path, f"{element} result[{i}]", r) for i, r in enumerate(table["result"]))
        by_arm = {}
        for arm in arms:
            if arm not in table:
                continue
            steps = table[arm].get("steps") if isinstance(table[arm], dict) else None
            if not isinstance(steps, list) or not steps:
                raise SkillsError(path, "an arm needs `steps = [...]`", f"[{name}.{arm}]")
            by_arm[arm] = tuple(_step(path, f"[{name}.{arm}] step {i + 1}", s) for i, s in enumerate(steps))
        sub_actions[name] = SubAction(name, results, by_arm)
    if not sub_actions:
        raise SkillsError(path, "no sub-actions in the file")
    return SkillBook(
        source=path, sub_actions=sub_actions,
        position_tolerance_mm=_number(path, "[checks]", "position_mm",
                                      checks.get("position_mm", DEFAULT_POSITION_TOLERANCE_MM)),
        tilt_tolerance_deg=_number(path, "[checks]", "tilt_deg",
                                   checks.get("tilt_deg", DEFAULT_TILT_TOLERANCE_DEG)),
    )
