"""Sub-actions as data (a product's `skills.toml`): what each one leaves in the cell, and how each
arm does it, as a list of skill primitives run by one interpreter (`cell/skills.py`).

Places are named frames of the scene (MuJoCo sites): `<fixture>.<site>` for a fixture's site,
`<piece>.<site>` for a site on a piece of the product being built, `cell.<warehouse>` for the
product's own pocket of a warehouse (product k uses cell k, thesis §4.3) and `box.slot` for its
slot of the box. `check_skills` holds a skills file against the product's layout and workflow
before anything is simulated.
"""

from dataclasses import dataclass, field
from pathlib import Path

from cell.agents import CellAgents
from cell.layout import ANGLE, BOX_SLOT, CELL_FRAME, MIN_LENGTH, Bound, Layout, nearest
from twin.errors import InputFileError
from twin.inputs import read_toml
from twin.mdp import WAIT, AssemblyMDP

# Each primitive with its required and optional keys (beyond `do`).
PRIMITIVES: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "finger_pick": (frozenset({"piece"}), frozenset({"grasp_height", "yaw", "offset", "lift", "from", "relative_to",
                                                     "opening"})),
    "vacuum_pick": (frozenset({"piece"}), frozenset({"at", "offset", "pull", "lift", "from"})),
    "release": (frozenset(), frozenset({"retreat"})),
    "acc_set": (frozenset({"fraction"}), frozenset({"loaded"})),
    "place": (frozenset({"piece", "at"}), frozenset({"yaw", "release_height", "by", "height", "flipped",
                                                     "approach", "settle_above", "frame_yaw", "retreat"})),
    "press": (frozenset({"at", "force", "attaches"}), frozenset({"tool", "offset", "travel"})),
    "screw": (frozenset({"piece", "thread"}), frozenset()),
    "present": (frozenset({"piece", "at"}), frozenset({"flipped"})),
    # Over a frame, the tool pointing down as a pick of `piece` takes it: waiting for a hand-off there.
    "move_over": (frozenset({"at", "height", "piece"}), frozenset({"tool"})),
    # Bimanual hand-offs: hold still until the other arm has attached a pair, taken the piece in
    # this hand, let go of it, held a piece out, or finished its steps.
    "wait_for": (frozenset(), frozenset({"attached", "held_by", "released_by", "idle", "presented_by"})),
}
# What a `wait_for` waits on: a pair of pieces attached, or another arm (held, released, idle, presented).
WAIT_KEYS = ("attached", "held_by", "released_by", "idle", "presented_by")
RESULT_KEYS = frozenset({"piece", "at", "height", "attached_to", "screwed_on", "yaw", "flipped", "position_mm",
                         "tilt_deg", "facing"})
DEFAULT_POSITION_TOLERANCE_MM = 3.0
DEFAULT_TILT_TOLERANCE_DEG = 5.0
# One arm reaches 559 mm (IRB 14000 datasheet, thesis appendix; ../shared/facts/yumi.md): no length
# in a step or a result goes past it.
REACH_M = 0.559


LENGTH = Bound(-REACH_M, REACH_M, "m")
# A press past 100 N is no press fit's of a collaborative arm's cell (the bundled products' are
# 5-25 N; ABB publishes no joint torque limits to take a bound from).
STEP_BOUNDS = {
    "force": Bound(0.1, 100.0, "N"),
    "fraction": Bound(0.01, 1.0, "(of the arm's limits)"),
    "grasp_height": Bound(0.0, REACH_M, "m"), "release_height": LENGTH, "height": LENGTH, "offset": LENGTH,
    "pull": Bound(0.0, REACH_M, "m"), "settle_above": Bound(0.0, REACH_M, "m"), "travel": Bound(0.0, REACH_M, "m"),
    # A place's retreat is one length up (a release's, a vector: VECTOR_KEYS).
    "retreat": Bound(MIN_LENGTH, REACH_M, "m"),
    "approach": Bound(MIN_LENGTH, REACH_M, "m"), "lift": Bound(MIN_LENGTH, REACH_M, "m"),
    "yaw": ANGLE, "frame_yaw": ANGLE,
    # Each finger's opening (m): the Smart Gripper's stroke is 25 mm (facts/yumi.md, SG).
    "opening": Bound(MIN_LENGTH, 0.025, "m"),
}
# Keys that are several lengths: (x, y) in a face's plane, a retreat's (x, y, z); and the flags.
VECTOR_KEYS = {("vacuum_pick", "offset"): 2, ("press", "offset"): 2, ("release", "retreat"): 3}
FLAG_KEYS = {("vacuum_pick", "lift"), ("place", "flipped"), ("present", "flipped"), ("acc_set", "loaded")}
# The file's tolerances, for every result: wider would pass a piece beside its seat (the shaker's
# small cap is 17 mm in radius) or tipped half over, a check that cannot fail. One result may be
# looser, for a piece that lies loose in a container, but not past a piece off its fixture
# altogether; its tilt may go unchecked (180 degrees: the shaker's manual, a roll lying any way in
# its glass, 37 mm).
TOLERANCE_BOUNDS = {"position_mm": Bound(0.01, 20.0, "mm"), "tilt_deg": Bound(0.01, 30.0, "degrees")}
RESULT_BOUNDS = {"height": LENGTH, "yaw": ANGLE, "position_mm": Bound(0.01, 100.0, "mm"),
                 "tilt_deg": Bound(0.01, 180.0, "degrees")}
# How `press` touches what it presses: with the closed fingertips or the suction cup's face.
PRESS_TOOLS = ("fingers", "vacuum")
# The keys of each primitive that name a piece, a frame (a site of the scene) or a pair of pieces.
PIECE_KEYS = ("piece", "by", "relative_to")
FRAME_KEYS = ("at", "from")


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
    # The piece (rigidly attached to this one) whose x goes along the `at` frame's x when the piece
    # is set there, as an arm that holds it by that piece sets it (the shaker's leash turned out of
    # the box by its large cap); None: the piece keeps its heading (or takes `yaw`).
    facing: str | None = None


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


def _bounded(path: Path, element: str, key: str, value: object, bound: Bound) -> float:
    """`value` as a number within `bound`, or one SkillsError naming the key and the bound."""
    if not bound.holds(value):
        raise SkillsError(path, f"'{key}' must be a finite number, {bound}, got {value!r}", element)
    return float(value)


def _step(path: Path, element: str, raw: object) -> Step:
    if not isinstance(raw, dict) or not isinstance(raw.get("do"), str):
        raise SkillsError(path, "a step is a table with `do = \"<primitive>\"`", element)
    primitive = raw["do"]
    if primitive not in PRIMITIVES:
        raise SkillsError(path, f"unknown primitive '{primitive}' (known: {', '.join(PRIMITIVES)})", element)
    args = {key: value for key, value in raw.items() if key != "do"}
    element = f"{element} {primitive}"
    required, optional = PRIMITIVES[primitive]
    _check_keys(path, element, args, required, optional)
    if {"yaw", "frame_yaw"} <= set(args):
        raise SkillsError(path, "give 'yaw' (from world x) or 'frame_yaw' (from the frame's x), not both", element)
    if primitive == "wait_for" and len(args) != 1:
        raise SkillsError(path, "wait_for takes one of attached, held_by, released_by, idle, presented_by", element)
    for key in list(args):
        size = VECTOR_KEYS.get((primitive, key))
        if (primitive, key) in FLAG_KEYS:
            if not isinstance(args[key], bool):
                raise SkillsError(path, f"'{key}' must be true or false, got {args[key]!r}", element)
        elif size is not None:
            if not isinstance(args[key], list) or len(args[key]) != size:
                raise SkillsError(path, f"'{key}' must be {size} numbers (m), got {args[key]!r}", element)
            args[key] = [_bounded(path, element, key, value, LENGTH) for value in args[key]]
        elif key in STEP_BOUNDS:
            args[key] = _bounded(path, element, key, args[key], STEP_BOUNDS[key])
    if primitive in ("press", "move_over") and args.get("tool", "fingers") not in PRESS_TOOLS:
        raise SkillsError(path, f"'tool' is one of {', '.join(PRESS_TOOLS)}, got {args['tool']!r}", element)
    for key in ("piece", "by", "relative_to", "at", "from", "thread", *WAIT_KEYS[1:]):
        if key in args and not isinstance(args[key], str):
            raise SkillsError(path, f"'{key}' must be a name, got {args[key]!r}", element)
    for key in ("attaches", "attached"):
        if key in args and (not isinstance(args[key], list) or len(args[key]) != 2
                            or not all(isinstance(v, str) for v in args[key])):
            raise SkillsError(path, f"'{key}' must be two piece names [child, parent], got {args[key]!r}", element)
    return Step(primitive, args)


def _result(path: Path, element: str, raw: object) -> PieceResult:
    if not isinstance(raw, dict):
        raise SkillsError(path, "a result is a table with `piece = \"<name>\"`", element)
    _check_keys(path, element, raw, frozenset({"piece"}), RESULT_KEYS - {"piece"})
    if not any(key in raw for key in ("at", "attached_to", "screwed_on")):
        raise SkillsError(path, "a result needs `at`, `attached_to` or `screwed_on`", element)
    yaw, height, position, tilt = (_bounded(path, element, key, raw[key], RESULT_BOUNDS[key]) if key in raw else None
                                   for key in ("yaw", "height", "position_mm", "tilt_deg"))
    flipped = raw.get("flipped", False)
    if not isinstance(flipped, bool):
        raise SkillsError(path, f"'flipped' must be true or false, got {flipped!r}", element)
    for key in ("piece", "at", "attached_to", "screwed_on", "facing"):
        if key in raw and not isinstance(raw[key], str):
            raise SkillsError(path, f"'{key}' must be a name, got {raw[key]!r}", element)
    if "facing" in raw and ("at" not in raw or "yaw" in raw):
        raise SkillsError(path, "'facing' turns a piece set `at` a frame: give it with `at`, and not with `yaw`",
                          element)
    return PieceResult(str(raw["piece"]), raw.get("at"), height or 0.0, yaw, raw.get("attached_to"),
                       raw.get("screwed_on"), position, tilt, flipped, raw.get("facing"))


def load_skills(path: str | Path, arms: tuple[str, ...]) -> SkillBook:
    """Read a skills file whose arms are the sub-agents `arms`; every problem is one SkillsError
    naming the file and the sub-action."""
    path = Path(path)
    raw = read_toml(path, lambda message: SkillsError(path, message), what="skills file")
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
    tolerances = {key: _bounded(path, "[checks]", key, checks.get(key, default), TOLERANCE_BOUNDS[key])
                  for key, default in (("position_mm", DEFAULT_POSITION_TOLERANCE_MM),
                                       ("tilt_deg", DEFAULT_TILT_TOLERANCE_DEG))}
    return SkillBook(source=path, sub_actions=sub_actions, position_tolerance_mm=tolerances["position_mm"],
                     tilt_tolerance_deg=tolerances["tilt_deg"])


def _refuse(book: SkillBook, element: str, message: str) -> None:
    raise SkillsError(book.source, message, element)


def workflow_pairs(mdp: AssemblyMDP) -> set[tuple[str, str]]:
    """Every (sub-action, sub-agent) that some action of the workflow's MDP assigns."""
    return {(mdp.sub_actions[index], agent) for row in mdp.action_table
            for agent, index in zip(mdp.sub_agents, row) if index}


def check_skills(book: SkillBook, layout: Layout, mdp: AssemblyMDP, agents: CellAgents) -> None:
    """Hold a skills file against the product before anything is simulated: every sub-action of the
    workflow has its result and, for each arm a panel selects, that arm's steps; every sub-action
    and arm of the file is one the workflow has; every piece, frame, attachment, thread and
    sub-agent the file names exists (a mistyped one with the nearest names). One SkillsError,
    naming the file and the key, for the first mistake."""
    pairs = workflow_pairs(mdp)
    names = [name for name in mdp.sub_actions if name != WAIT]
    for name in names:
        if name not in book.sub_actions:
            _refuse(book, f"[{name}]", f"the workflow {mdp.source} has this sub-action and the skills file has no "
                                       "table for it (its `result`, and the steps of each arm its panels select)")
        for agent in sorted(a for s, a in pairs if s == name and a in agents.arms):
            if agent not in book.sub_actions[name].arms:
                _refuse(book, f"[{name}.{agent}]", f"a panel of the workflow {mdp.source} selects {agent} for {name}, "
                                                   "and the skills file has no steps for it")
    for name, sub_action in book.sub_actions.items():
        if name not in names:
            _refuse(book, f"[{name}]", f"the workflow {mdp.source} has no panel {name} {nearest(name, set(names))}")
        for agent in sub_action.arms:
            if (name, agent) not in pairs:
                _refuse(book, f"[{name}.{agent}]", f"no panel of {name} in the workflow {mdp.source} selects {agent}")
        for index, result in enumerate(sub_action.results):
            _check_result(book, layout, f"[{name}] result[{index}]", result)
        for agent, steps in sub_action.arms.items():
            for number, step in enumerate(steps, start=1):
                _check_step(book, layout, mdp, agents, f"[{name}.{agent}] step {number} {step.primitive}", agent, step)


def _check_piece(book: SkillBook, layout: Layout, element: str, key: str, piece: str) -> None:
    if piece not in layout.pieces:
        _refuse(book, element, f"'{key}': no piece named '{piece}' in {layout.path} {nearest(piece, set(layout.pieces))}")


def _check_frame(book: SkillBook, layout: Layout, element: str, key: str, frame: str) -> None:
    frames = layout.frames()
    if frame not in frames:
        _refuse(book, element, f"'{key}': no frame '{frame}' in the cell or {layout.path} {nearest(frame, frames)}")


def _check_join(book: SkillBook, layout: Layout, element: str, key: str, child: str, parent: str) -> None:
    _check_piece(book, layout, element, key, child)
    _check_piece(book, layout, element, key, parent)
    if not layout.joins(child, parent):
        _refuse(book, element, f"'{key}': {layout.path} declares no press fit or tether of {child} to {parent}")


def _check_thread(book: SkillBook, layout: Layout, element: str, key: str, frame: str, piece: str) -> None:
    thread = layout.thread(frame)
    if thread is None:
        _refuse(book, element, f"'{key}': no thread '{frame}' in {layout.path} "
                               f"{nearest(frame, {t.frame for t in layout.threads})}")
    if thread.child != piece:
        _refuse(book, element, f"'{key}': the thread {frame} takes the {thread.child} ({layout.path}), not the {piece}")


def _check_result(book: SkillBook, layout: Layout, element: str, result: PieceResult) -> None:
    _check_piece(book, layout, element, "piece", result.piece)
    if result.at is not None:
        _check_frame(book, layout, element, "at", result.at)
    if result.facing is not None:
        _check_piece(book, layout, element, "facing", result.facing)
    if result.attached_to is not None:
        _check_join(book, layout, element, "attached_to", result.piece, result.attached_to)
    if result.screwed_on is not None:
        _check_thread(book, layout, element, "screwed_on", result.screwed_on, result.piece)


def _check_step(book: SkillBook, layout: Layout, mdp: AssemblyMDP, agents: CellAgents, element: str, agent: str,
                step: Step) -> None:
    args, side = step.args, agents.arms[agent]
    for key in PIECE_KEYS:
        if key in args:
            _check_piece(book, layout, element, key, args[key])
    for key in FRAME_KEYS:
        if key in args:
            _check_frame(book, layout, element, key, args[key])
    for key in ("attaches", "attached"):
        if key in args:
            _check_join(book, layout, element, key, *args[key])
    if "thread" in args:
        _check_thread(book, layout, element, "thread", args["thread"], args["piece"])
    for key in WAIT_KEYS[1:]:
        if key in args and args[key] not in (agents.arms if key != "idle" else mdp.sub_agents):
            known = set(agents.arms if key != "idle" else mdp.sub_agents)
            _refuse(book, element, f"'{key}': '{args[key]}' is not {'an arm' if key != 'idle' else 'a sub-agent'} "
                                   f"of the workflow {mdp.source} {nearest(args[key], known)}")
    # The arm must be able to reach where it works: a target for it there, which `reach` checks.
    owner, _, place = args.get("from", "").partition(".")
    if owner == CELL_FRAME:
        warehouse = layout.warehouses[place]
        if args["piece"] != warehouse.piece:
            _refuse(book, element, f"'from': {args['from']} holds {warehouse.piece} pieces, not the {args['piece']}")
        if not any(target.arm == side for target in warehouse.targets):
            _refuse(book, element, f"the {side} arm picks from {args['from']}, and {layout.path} "
                                   f"warehouses.{place}.targets has no target for it")
    at = args.get("at", "")
    owner = at.partition(".")[0]
    elements = {**{name: fixture.targets for name, fixture in layout.fixtures.items()},
                BOX_SLOT.partition(".")[0]: layout.box.targets}
    if step.primitive in ("place", "press", "present") and owner in elements:
        if not any(target.arm == side for target in elements[owner]):
            where = f"fixtures.{owner}" if owner in layout.fixtures else "box"
            _refuse(book, element, f"the {side} arm works at {at}, and {layout.path} {where}.targets has no target "
                                   "for it")
