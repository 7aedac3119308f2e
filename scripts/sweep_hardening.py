"""A hostile user's sweep of the physics commands (issue 21): `calibrate`, `play`, `scene`, `reach`,
`adapt`, `plan --dispatch event` and `train` run with bad options, bad files, outputs onto their
inputs, full disks and signals, each in a scratch copy of the project, and each outcome held to the
README's promise:

- a refusal is exit 2 and one line on stderr, `yumi-cell <command>: error: ...`, naming what it says
  (progress lines aside); a signal is exit 130 (SIGINT) or 143 (SIGTERM) and one `interrupted` line;
- never a traceback, a native crash, an ignored exception, rerun's ANSI log lines or a hang;
- no file of the scratch project changed but the outputs the case writes, nothing left in the
  temporary folder and no half-written output beside the outputs.

    PYTHONPATH=. python3 scripts/sweep_hardening.py              # every case, 2 at a time
    PYTHONPATH=. python3 scripts/sweep_hardening.py --only 9,10  # the cases of some causes

A signal that comes while the interpreter itself starts (its site imports, before the console
script's first line: 50-200 ms here) meets Python's defaults, not yumi-cell's handlers: SIGTERM ends
the process (a shell shows exit 143, there is no line); such an outcome counts as clean and is
reported apart. Each case is named by the cause of the issue it belongs to (1-22; 0: cases of no listed cause). A
full disk is a small tmpfs filled to its last byte, mounted where this runs as root (those cases
are skipped elsewhere).
Prints a table per cause and every case that broke the promise; exit 1 when one did.
"""

import argparse
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT_PARTS = ("cell", "scheduler", "twin", "assets")
PRODUCT = "assets/products/shaker"
# A quick physics run: the first robot sub-action in one cell, from the human-built WIP.
QUICK = ["--cells", "1", "--sub-actions", "Place_C1", "--setup", "human"]
# The progress lines of the sweeps (twin.parallel.Progress) and of a playback.
PROGRESS = re.compile(r"^[\w -]+: (\d+/\d+ .* done|product \d+ of \d+ \(simulated .*\))$")
CASE_TIMEOUT_S = 120


@dataclass
class Case:
    """One command line in a scratch project: `prepare(folder)` edits its files first; `expect` is
    "refused" (exit 2), "runs" (exit 0 or 1: the command did its work), or "signal" (exit 130/143
    after `signal_after` seconds); `outputs` are the files it may write; `says` must be in the
    error line."""

    cause: int
    name: str
    argv: list[str]
    expect: str = "refused"
    prepare: Callable[[Path], None] | None = None
    outputs: tuple[str, ...] = ()
    says: str = ""
    signal_after: float | None = None
    signum: int = signal.SIGTERM
    full_disk: bool = False
    file_size_kb: int | None = None  # a `ulimit -f` on the command: writes past it fail (EFBIG)
    env: dict[str, str] = field(default_factory=dict)


def edit(file: str, old: str, new: str, count: int = 1) -> Callable[[Path], None]:
    """A `prepare` that replaces `old` by `new` in a file of the scratch project."""
    def prepare(folder: Path) -> None:
        path = folder / file
        text = path.read_text()
        if old not in text:
            raise ValueError(f"{file} has no {old!r}: the sweep's case is out of date")
        path.write_text(text.replace(old, new, count))
    return prepare


def write(file: str, text: str | bytes) -> Callable[[Path], None]:
    def prepare(folder: Path) -> None:
        path = folder / file
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return prepare


def both(*prepares: Callable[[Path], None]) -> Callable[[Path], None]:
    def prepare(folder: Path) -> None:
        for step in prepares:
            step(folder)
    return prepare


SKILLS, LAYOUT, HUMAN = f"{PRODUCT}/skills.toml", f"{PRODUCT}/product.toml", f"{PRODUCT}/human.toml"
CELL = "assets/cell/cell.toml"
INPUTS = {"workflow": f"{PRODUCT}/workflow.drawio", "product": LAYOUT, "skills": SKILLS, "human": HUMAN,
          "calibrated": f"{PRODUCT}/calibrated.toml", "reference": f"{PRODUCT}/reference.toml",
          "fixture": f"{PRODUCT}/hand_press.xml", "cell": CELL, "robot": "assets/yumi/yumi.xml"}
# The files each command with outputs reads (no output may replace one of them).
READS = {"calibrate": ("workflow", "product", "skills", "human", "reference", "fixture", "cell", "robot"),
         "play": ("workflow", "product", "skills", "calibrated", "fixture", "cell", "robot"),
         "scene": ("workflow", "product", "fixture", "cell", "robot"),
         "adapt": ("workflow", "calibrated"), "train": ("workflow", "calibrated"), "compile": ("workflow",)}
OUTPUT_OPTIONS = {"calibrate": ("--out", "--rrd"), "play": ("--rrd",), "scene": ("--rrd",),
                  "adapt": ("--rrd", "--plot"), "train": ("--rrd",), "compile": ("--out",)}
# Arguments that make each command quick where it runs at all.
FAST = {"calibrate": QUICK, "play": ["--products", "1"], "scene": [], "compile": [],
        "adapt": ["--products", "2", "--fatigue-after", "1", "--tests", "1", "--memory", "2",
                  "--algorithm", "policy-iteration"],
        "train": ["--algorithm", "model-based", "--seeds", "1", "--episodes", "5"]}


def output_cases() -> list[Case]:
    """Causes 1 and 20: every output option onto every file its command reads, directly and through
    a link; an output path that ends in /."""
    cases = []
    for command, options in OUTPUT_OPTIONS.items():
        for option in options:
            for name in READS[command]:
                cases.append(Case(1, f"{command} {option} onto its {name} file",
                                  [command, *FAST[command], option, INPUTS[name]], says="refusing to overwrite"))
            cases.append(Case(1, f"{command} {option} through a link onto its workflow",
                              [command, *FAST[command], option, "link.out"],
                              prepare=lambda folder: (folder / "link.out").symlink_to(folder / INPUTS["workflow"]),
                              says="refusing to overwrite"))
            cases.append(Case(20, f"{command} {option} ending in /", [command, *FAST[command], option, "results/"],
                              says="ends in /"))
    return cases


def skills_cases() -> list[Case]:
    """Causes 2, 3, 5, 6: a skills file naming what does not exist, or numbers out of range."""
    mistakes = [
        (2, "an unknown frame", 'at = "caps_support.small_cap_seat" },', 'at = "caps_support.seat" },', "no frame"),
        (2, "an unknown piece", 'piece = "small_cap", from', 'piece = "smallcap", from', "no piece"),
        (2, "an unknown warehouse cell", 'from = "cell.small_caps"', 'from = "cell.caps"', "no frame"),
        (2, "an attaches pair never declared", 'attaches = ["small_cap", "large_cap"]',
         'attaches = ["small_cap", "filter"]', "declares no press fit"),
        (2, "an unknown thread", 'thread = "large_cap.spout"', 'thread = "large_cap.spot"', "no thread"),
        (2, "wait_for presented_by an unknown arm", 'presented_by = "YuMiL"', 'presented_by = "YuMiM"', "not an arm"),
        (2, "a result at an unknown frame", 'result = [{ piece = "small_cap", at = "caps_support.small_cap_seat" }]',
         'result = [{ piece = "small_cap", at = "caps_support.nowhere" }]', "no frame"),
        (2, "a result of an unknown piece", 'result = [{ piece = "small_cap", attached_to = "large_cap" }]',
         'result = [{ piece = "smallcap", attached_to = "large_cap" }]', "no piece"),
        (3, "a sub-action the workflow lacks", "[checks]", '[Polish]\nresult = [{ piece = "glass", at = "cell.glasses" }]\n\n[checks]',
         "has no panel Polish"),
        (3, "an arm the workflow lacks", "[Place_C1.YuMiR]", "[Place_C1.YuMiX]", "unknown key 'YuMiX'"),
        (3, "an arm no panel selects", "[Place_C2]\n", '[Place_C1.YuMiL]\nsteps = [{ do = "release" }]\n\n[Place_C2]\n',
         "selects YuMiL"),
        (5, "a tool the gripper lacks", 'tool = "vacuum" }', 'tool = "laser" }', "'tool'"),
        (5, "wait_for idle of nobody", 'idle = "YuMiL"', 'idle = "Nobody"', "not a sub-agent"),
        (5, "a negative check tolerance", "position_mm = 4.0", "position_mm = -1", "'position_mm'"),
        (5, "a check tolerance no run can fail", "tilt_deg = 6.0", "tilt_deg = 170", "'tilt_deg'"),
        (5, "a press of 1e308 N", "force = 25,", "force = 1e308,", "'force'"),
        (5, "a press of 0 N", "force = 25,", "force = 0,", "'force'"),
        (5, "a grasp height past the reach", "grasp_height = 0.095,", "grasp_height = 3.0,", "'grasp_height'"),
        (5, "a yaw of nan", "yaw = -135 }", "yaw = nan }", "'yaw'"),
        (5, "an AccSet above the limits", "fraction = 0.5 }", "fraction = 5 }", "'fraction'"),
        (5, "a retreat of two numbers", "retreat = [0, 0.18, 0.08]", "retreat = [0, 0.18]", "'retreat'"),
        (5, "a result yaw of inf", "yaw = -90 }]", "yaw = inf }]", "'yaw'"),
        (5, "a name that is a number", 'piece = "small_cap", from', "piece = 3, from", "'piece'"),
        (6, "a panel's arm without steps", '[Place_C1.YuMiR]\nsteps = [', '[Place_C1.YuMiR]\nsteeps = [', "steps"),
        (6, "an empty list of steps", '[Press_Leash.YuMiR]\nsteps = [', '[Press_Leash.YuMiR]\nsteps = []\nold = [',
         "steps"),
        (6, "a step without do", '{ do = "release" }', '{ done = "release" }', "do ="),
        (6, "an unknown primitive", '{ do = "release" }', '{ do = "teleport" }', "unknown primitive"),
    ]
    cases = [Case(cause, f"skills: {name}", ["calibrate", *QUICK], prepare=edit(SKILLS, old, new), says=says)
             for cause, name, old, new, says in mistakes]
    cases.append(Case(4, "skills mistake under --jobs 2", ["calibrate", "--cells", "1-2", "--jobs", "2"],
                      prepare=edit(SKILLS, 'tool = "vacuum" }', 'tool = "laser" }'), says="'tool'"))
    return cases


def layout_cases() -> list[Case]:
    """Causes 7 and 8: product and cell files that MuJoCo or Python would reject or crash on."""
    mistakes = [
        (7, "a ring of 1 segment", "segments = 16", "segments = 1", "segments"),
        (7, "a ring of 0.5 segments", "segments = 16", "segments = 0.5", "segments"),
        (7, "a ring of 1e8 segments", "segments = 16", "segments = 100000000", "segments"),
        (7, "a duplicate site name", '{ name = "side",', '{ name = "inside",', "inside"),
        (7, "a mass of 1e-12", "mass = 0.025 }]", "mass = 1e-12 }]", "mass"),
        (7, "a mass of 50 kg", "mass = 0.025 }]", "mass = 50 }]", "mass"),
        (7, "a size of nan", "size = [0.040, 0.0125]", "size = [nan, 0.0125]", "size"),
        (7, "a negative size", "size = [0.040, 0.0125]", "size = [-0.040, 0.0125]", "size"),
        (7, "a piece 1e300 m away", "pos = [0, 0, 0.0125]", "pos = [1e300, 0, 0.0125]", "pos"),
        (7, "a press-fit force of inf", "force = 15", "force = inf", "force"),
    ]
    cases = [Case(cause, f"product: {name}", ["scene", "--rrd", "scene.rrd"], prepare=edit(LAYOUT, old, new),
                  says=says, outputs=("scene.rrd",)) for cause, name, old, new, says in mistakes]
    for command, argv in (("scene", ["scene", "--rrd", "scene.rrd"]), ("calibrate", ["calibrate", *QUICK]),
                          ("play", ["play", "--products", "1", "--rrd", "play.rrd"])):
        cases.append(Case(8, f"{command}: a table top 1e300 m high", argv, outputs=("scene.rrd", "play.rrd"),
                          prepare=_cell_edit("top_height", "1e300"), says="top_height"))
    cases.append(Case(8, "scene: a table top nan high", ["scene", "--rrd", "scene.rrd"], outputs=("scene.rrd",),
                      prepare=_cell_edit("top_height", "nan"), says="top_height"))
    cases.append(Case(8, "scene: a fixture MJCF with a DOCTYPE", ["scene", "--rrd", "scene.rrd"], outputs=("scene.rrd",),
                      prepare=edit(INPUTS["fixture"], "<mujoco", '<!DOCTYPE m [<!ENTITY e SYSTEM "/etc/passwd">]>\n<mujoco'),
                      says="DOCTYPE"))
    cases.append(Case(8, "scene: a fixture MJCF that includes a file", ["scene", "--rrd", "scene.rrd"],
                      outputs=("scene.rrd",), prepare=_fixture_include, says="include"))
    return cases


def _cell_edit(key: str, value: str) -> Callable[[Path], None]:
    def prepare(folder: Path) -> None:
        path = folder / CELL
        text, count = re.subn(rf"^{key} = .*$", f"{key} = {value}", path.read_text(), count=1, flags=re.M)
        if not count:
            raise ValueError(f"{CELL} has no {key}: the sweep's case is out of date")
        path.write_text(text)
    return prepare


def _fixture_include(folder: Path) -> None:
    path = folder / INPUTS["fixture"]
    text = path.read_text()
    index = text.index(">", text.index("<mujoco")) + 1
    path.write_text(text[:index] + '\n  <include file="../../../../../etc/hostname"/>' + text[index:])


def _nested(depth: int) -> str:
    return '{"schedule": ' + "[" * depth + "]" * depth + "}"


def schedule_cases(event: str) -> list[Case]:
    """Causes 9 and 10: schedule files a careless or hostile user gives `play --schedule`."""
    steps = ["play", "--products", "1", "--rrd", "play.rrd", "--schedule", "schedule.json"]
    events = [*steps, "--dispatch", "event"]
    first = json.loads(event)["schedule"][0]
    entry = json.dumps(first)

    def event_file(change: Callable[[dict], None]) -> Callable[[Path], None]:
        document = json.loads(event)
        change(document)
        return write("schedule.json", json.dumps(document))

    def set_first(key: str, value: object) -> Callable[[dict], None]:
        return lambda document: document["schedule"][0].__setitem__(key, value)

    cases = [
        Case(9, "200 000 nested brackets", steps, prepare=write("schedule.json", _nested(200_000))),
        Case(9, "a list as a sub-action", events, prepare=event_file(set_first("sub_action", ["Place_C1"]))),
        Case(9, "a dict as a sub-action", events, prepare=event_file(set_first("sub_action", {"a": 1}))),
        Case(9, "a 401-digit start", events,
             prepare=write("schedule.json", event.replace('"start": 0.0', '"start": 1' + "0" * 400, 1))),
        Case(9, "/dev/zero", [*steps[:-1], "/dev/zero"]),
        Case(9, "a FIFO", [*steps[:-1], "fifo"], prepare=lambda folder: os.mkfifo(folder / "fifo")),
        Case(9, "a folder", [*steps[:-1], "assets"]),
        Case(9, "not UTF-8", steps, prepare=write("schedule.json", b"\xff\xfe{")),
        Case(9, "a 20 MB file", steps, prepare=write("schedule.json", " " * 20_000_000 + "[]")),
        Case(10, "a NaN start", events, prepare=write("schedule.json", event.replace('"start": 0.0', '"start": NaN', 1))),
        Case(10, "a negative start", events, prepare=event_file(set_first("start", -5.0))),
        Case(10, "an infinite end", events,
             prepare=write("schedule.json", event.replace(f'"end": {first["end"]}', '"end": Infinity', 1))),
        Case(10, "a duplicated entry", events,
             prepare=write("schedule.json", event.replace(entry, f"{entry}, {entry}", 1))),
        Case(10, "an entry of an unknown agent", events, prepare=event_file(set_first("agent", "Robot"))),
    ]
    for case in cases:
        case.outputs = ("play.rrd",)
    return cases


def bound_cases() -> list[Case]:
    """Causes 11, 12, 16, 17 and options of no listed cause: every number bounded and finite, every
    table held against the workflow, before any work."""
    adapt = ["adapt", "--products", "2", "--fatigue-after", "1", "--tests", "1", "--memory", "2"]
    cases = [
        Case(11, "calibrate --runs-per-cell 1e9", ["calibrate", "--runs-per-cell", "1000000000"], says="--runs-per-cell"),
        Case(11, "calibrate --jobs 1e9", ["calibrate", "--jobs", "1000000000"], says="--jobs"),
        Case(11, "adapt --memory 1e9", ["adapt", "--memory", "1000000000"], says="--memory"),
        Case(11, "adapt --tests 1e9", ["adapt", "--tests", "1000000000"], says="--tests"),
        Case(11, "adapt --products 1e9", ["adapt", "--products", "1000000000"], says="--products"),
        Case(11, "adapt --jobs 0", [*adapt, "--jobs", "0"], says="--jobs"),
        Case(12, "adapt --fatigue 1e308", [*adapt, "--fatigue", "1e308"], says="--fatigue"),
        Case(12, "adapt --fatigue inf", [*adapt, "--fatigue", "inf"], says="--fatigue"),
        Case(12, "adapt --fatigue nan", [*adapt, "--fatigue", "nan"], says="--fatigue"),
        Case(12, "adapt --fatigue -1", [*adapt, "--fatigue", "-1"], says="--fatigue"),
        Case(0, "adapt --tolerance nan", [*adapt, "--tolerance", "nan"], says="--tolerance"),
        Case(0, "calibrate --perturb nan 0", ["calibrate", *QUICK, "--perturb", "nan", "0"], says="--perturb"),
        Case(0, "calibrate --perturb 0 inf", ["calibrate", *QUICK, "--perturb", "0", "inf"], says="--perturb"),
        Case(0, "calibrate --seed -1", ["calibrate", *QUICK, "--seed", "-1"], says="--seed"),
        Case(0, "play --products 0", ["play", "--products", "0", "--rrd", "play.rrd"], says="--products"),
        Case(0, "play --products 7 (the shaker has 6)", ["play", "--products", "7", "--rrd", "play.rrd"],
             says="--products"),
        Case(0, "play --human-var nan", ["play", "--products", "1", "--human-var", "nan", "--rrd", "play.rrd"],
             says="--human-var"),
        Case(0, "plan --dispatch event --max-search-states 0", ["plan", "--dispatch", "event", "--max-search-states", "0"],
             says="--max-search-states"),
        Case(0, "train model-based --episodes 1e9", ["train", "--algorithm", "model-based", "--episodes", "1000000000"],
             says="--episodes"),
        Case(0, "a product that does not exist", ["calibrate", "--product", "teapot"], says="teapot"),
        Case(0, "--layout /dev/zero", ["calibrate", "--layout", "/dev/zero"], says="/dev/zero"),
        Case(0, "--skills a folder", ["calibrate", "--skills", "assets"], says="assets"),
        Case(0, "--durations /dev/zero", ["play", "--durations", "/dev/zero", "--rrd", "play.rrd"], says="/dev/zero"),
        Case(0, "a durations mean of 1e308", ["play", "--products", "1", "--rrd", "play.rrd"],
             prepare=edit(INPUTS["calibrated"], "Human = { mean = 3.9392", "Human = { mean = 1e308"), says="mean"),
        Case(0, "skills not UTF-8", ["calibrate", *QUICK], prepare=write(SKILLS, b"\xff\xfe\x00"), says="UTF-8"),
        Case(0, "an empty product file", ["calibrate", *QUICK], prepare=write(LAYOUT, ""), says="product.toml"),
    ]
    human_mistakes = [
        ("an unknown sub-action", "[Place_C1]\n", "[Place_C9]\n", "not in workflow"),
        ("an unknown sub-agent", "[Place_C1]\nHuman", "[Place_C1]\nHumann", "Humann"),
        ("a missing human row", "[Place_C1]\nHuman = { mean = 3.9392, var = 0.25 }\n", "", "no duration"),
        ("a robot row", "[Place_C1]\nHuman = { mean = 3.9392, var = 0.25 }\n",
         "[Place_C1]\nHuman = { mean = 3.9392, var = 0.25 }\nYuMiR = { mean = 1, var = 0.1 }\n", "not a human"),
    ]
    cases += [Case(16, f"--human with {name}", ["calibrate", *QUICK, "--out", "table.toml"], outputs=("table.toml",),
                   prepare=edit(HUMAN, old, new), says=says) for name, old, new, says in human_mistakes]
    cases += [Case(17, f"--cells {cells}", ["calibrate", "--cells", cells], says="--cells")
              for cells in ("1,3-1", "2,5-3", "1-", "-2", "0", "1,,2", "x", "1-1000000000", "7")]
    return cases


def two_output_cases() -> list[Case]:
    """Causes 13, 14, 15, 19: several outputs, full disks, an extra that is not installed."""
    cases = [
        Case(14, "calibrate --out X --rrd X", ["calibrate", "--out", "x.out", "--rrd", "x.out"], says="x.out"),
        Case(14, "calibrate --out X --rrd link-to-X", ["calibrate", "--out", "x.out", "--rrd", "y.out"],
             prepare=lambda folder: (folder / "y.out").symlink_to(folder / "x.out"), says="y.out"),
        Case(13, "adapt --plot X --rrd X", ["adapt", *FAST["adapt"], "--plot", "x.png", "--rrd", "x.png"],
             says="x.png"),
        Case(13, "adapt --rrd onto a full disk keeps --plot's earlier file",
             ["adapt", *FAST["adapt"], "--plot", "figure.png", "--rrd", "{disk}/curves.rrd"],
             prepare=write("figure.png", b"the earlier figure"), expect="any", full_disk=True,
             outputs=("{disk}/curves.rrd",)),
        Case(15, "calibrate --rrd onto a full disk", ["calibrate", *QUICK, "--rrd", "{disk}/runs.rrd"],
             full_disk=True, says="{disk}/runs.rrd"),
        Case(15, "calibrate --rrd onto a full disk, 2 workers",
             ["calibrate", "--cells", "1-2", "--sub-actions", "Place_C1", "--setup", "human", "--jobs", "2",
              "--rrd", "{disk}/runs.rrd"], full_disk=True, says="{disk}/runs.rrd"),
        Case(15, "play --rrd onto a full disk", ["play", "--products", "1", "--rrd", "{disk}/play.rrd"],
             full_disk=True, says="{disk}/play.rrd"),
        Case(15, "calibrate with a full TMPDIR", ["calibrate", *QUICK, "--rrd", "runs.rrd", "--out", "t.toml"],
             expect="runs", env={"TMPDIR": "{disk}"}, full_disk=True, outputs=("runs.rrd", "t.toml")),
        Case(15, "calibrate --rrd past a file-size limit (ulimit -f)", ["calibrate", *QUICK, "--rrd", "runs.rrd"],
             file_size_kb=512, says="runs.rrd: cannot be written"),
        Case(19, "adapt --plot without matplotlib", ["adapt", "--plot", "figure.png"],
             prepare=write("blocked/matplotlib/__init__.py", "raise ImportError('matplotlib is blocked')\n"),
             env={"PYTHONPATH": "{folder}/blocked:{folder}"}, says="plots"),
    ]
    return cases


def signal_cases(seed: int) -> list[Case]:
    """Causes 18, 21, 22: SIGINT and SIGTERM at moments from the first import to mid-run, under
    local workers and Ray; the output must not appear."""
    import random

    rng = random.Random(seed)
    run = ["calibrate", "--cells", "1-2", "--out", "table.toml", "--rrd", "runs.rrd"]
    cases = []
    for signum, name in ((signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")):
        for after in (0.02, 0.1, 0.3, *sorted(round(rng.uniform(0.3, 3.0), 2) for _ in range(4)), 8.0):
            cause = 21 if after < 1.0 else 22
            cases.append(Case(cause, f"{name} after {after} s", run, expect="signal", signal_after=after,
                              signum=signum, outputs=("table.toml", "runs.rrd")))
        cases.append(Case(18, f"{name} under --ray after 15 s", [*run, "--jobs", "2", "--ray"], expect="signal",
                          signal_after=15.0, signum=signum, outputs=("table.toml", "runs.rrd")))
    cases.append(Case(4, "a full disk in a Ray worker",
                      ["calibrate", "--cells", "1-2", "--sub-actions", "Place_C1", "--setup", "human", "--jobs", "2",
                       "--ray", "--rrd", "{disk}/runs.rrd"], full_disk=True, says="{disk}/runs.rrd"))
    return cases


# ---- running a case -----------------------------------------------------------------------------

def _digest(folder: Path, skip: set[Path]) -> dict[str, str]:
    files = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.is_symlink() and path not in skip and "__pycache__" not in path.parts:
            files[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return files


@dataclass
class Outcome:
    case: Case
    code: int | None
    stderr: str
    seconds: float
    problems: list[str]

    @property
    def clean(self) -> bool:
        return not self.problems


def run_case(case: Case, python: str) -> Outcome:
    with tempfile.TemporaryDirectory(prefix="yumi-cell-sweep-") as scratch:
        folder = Path(scratch) / "project"
        for part in PROJECT_PARTS:
            shutil.copytree(ROOT / part, folder / part, ignore=shutil.ignore_patterns("__pycache__"))
        temporary = Path(scratch) / "tmp"
        temporary.mkdir()
        disk = Path(scratch) / "disk" if case.full_disk else None
        try:
            if disk is not None:
                _mount_full_disk(disk)
            return _run_in(case, python, folder, temporary, disk)
        finally:
            if disk is not None:
                # Lazily: a process the case left behind may still hold a file there.
                subprocess.run(["umount", "--lazy", str(disk)], capture_output=True)


def _mount_full_disk(disk: Path) -> None:
    """A small tmpfs at `disk`, filled to the last byte: the first real write there fails."""
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)], check=True, capture_output=True)
    filler = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(filler, b"\0" * 4096):  # unbuffered: the last write fails, not a close
            pass
    except OSError:
        pass
    finally:
        os.close(filler)


def _run_in(case: Case, python: str, folder: Path, temporary: Path, disk: Path | None) -> Outcome:
    substitute = {"{disk}": str(disk), "{folder}": str(folder)}

    def filled(text: str) -> str:
        for key, value in substitute.items():
            text = text.replace(key, value)
        return text

    if case.prepare is not None:
        case.prepare(folder)
    outputs = {(folder / filled(o)).resolve() for o in case.outputs}
    before = _digest(folder, outputs)
    argv = [filled(a) for a in case.argv]
    env = {**os.environ, "PYTHONPATH": str(folder), "TMPDIR": str(temporary), "NO_COLOR": "1",
           **{key: filled(value) for key, value in case.env.items()}}
    started = time.monotonic()
    command = [python, "-m", "scheduler.cli", *argv]
    if case.file_size_kb is not None:
        command = ["bash", "-c", f'ulimit -f {case.file_size_kb}; exec "$0" "$@"', *command]
    process = subprocess.Popen(command, cwd=folder, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    problems: list[str] = []
    try:
        if case.signal_after is not None:
            try:
                process.wait(timeout=case.signal_after)
                problems.append(f"ended (exit {process.returncode}) before the signal at {case.signal_after} s")
            except subprocess.TimeoutExpired:
                # Ctrl-C reaches the terminal's whole process group; `kill` the one process.
                if case.signum == signal.SIGINT:
                    os.killpg(process.pid, signal.SIGINT)
                else:
                    process.send_signal(case.signum)
        _, stderr = process.communicate(timeout=CASE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        _, stderr = process.communicate()
        problems.append(f"still running after {CASE_TIMEOUT_S} s")
    seconds = time.monotonic() - started
    time.sleep(0.2)
    try:  # a worker left behind by the command
        os.killpg(process.pid, 0)
        problems.append("a process of its group is still alive")
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    code = process.returncode
    problems += judge(case, code, stderr, filled)
    after = _digest(folder, outputs)
    changed = sorted(name for name in set(before) | set(after) if before.get(name) != after.get(name))
    problems += [f"changed {name}" for name in changed]
    if case.expect == "signal":
        problems += [f"wrote {o.name} after the signal" for o in outputs if o.exists()]
    # Ray keeps its session's logs under $TMPDIR/ray by design (ray.init's _temp_dir), for every run.
    left = [p.name for p in temporary.iterdir() if p.name != "ray"]
    left += [p.name for p in folder.rglob("*") if re.search(r"\.(tmp|probe|parts)$", p.name)]
    if disk is not None:
        left += [p.name for p in disk.rglob("*") if p.name != "filler" and p.resolve() not in outputs]
    problems += [f"left {name}" for name in left]
    return Outcome(case, code, stderr, seconds, problems)


def judge(case: Case, code: int | None, stderr: str, filled: Callable[[str], str]) -> list[str]:
    """What in the exit code and stderr breaks the promise."""
    problems = []
    lines = [line for line in stderr.replace("\r", "\n").splitlines() if line.strip() and not PROGRESS.match(line)]
    command = case.argv[0]
    for marker, problem in (("Traceback", "a traceback"), ("Exception ignored", "an ignored exception"),
                            ("\x1b[", "ANSI escapes (a library's log line)"), ("*** ", "a crash dump")):
        if marker in stderr:
            problems.append(problem)
    if code is not None and case.expect != "signal" and (code < 0 or code >= 128):
        problems.append(f"killed (exit {code})")
    if case.expect == "refused":
        if code != 2:
            problems.append(f"exit {code}, not 2")
        errors = [line for line in lines if line.startswith(f"yumi-cell {command}: error: ")]
        if len(errors) != 1 or len(lines) != 1:
            problems.append(f"{len(lines)} lines on stderr, not one error line")
        elif case.says and filled(case.says) not in errors[0]:
            problems.append(f"the error does not say {filled(case.says)!r}")
    elif case.expect == "runs":
        if code not in (0, 1):
            problems.append(f"exit {code}, not 0 or 1")
    elif case.expect == "signal" and code == -case.signum and not lines:
        pass  # ended by the signal's own default action, in the interpreter's start-up (the module's docstring)
    elif case.expect == "signal":
        wanted = 128 + case.signum
        if code != wanted:
            problems.append(f"exit {code}, not {wanted}")
        if not lines or not lines[-1].startswith(f"yumi-cell {command}: interrupted") or len(lines) != 1:
            problems.append(f"{len(lines)} lines on stderr, not one 'interrupted' line")
    elif code not in (0, 1, 2):
        problems.append(f"exit {code}")
    elif code == 2 and len(lines) != 1:
        problems.append(f"{len(lines)} lines on stderr with exit 2")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2, help="cases at a time (default 2)")
    parser.add_argument("--only", type=lambda text: {int(c) for c in text.split(",")}, default=None,
                        metavar="CAUSES", help="only the cases of these causes, e.g. 9,10")
    parser.add_argument("--seed", type=int, default=0, help="seed of the signals' random moments (default 0)")
    parser.add_argument("--json", metavar="FILE", help="also write every outcome as JSON here")
    args = parser.parse_args()
    # A shell's background job ignores SIGINT, and a child inherits that: the commands must get
    # Ctrl-C as from a terminal.
    signal.signal(signal.SIGINT, signal.default_int_handler)

    event = subprocess.run([sys.executable, "-m", "scheduler.cli", "plan", "--dispatch", "event", "--json"],
                           cwd=ROOT, capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout
    cases = [*output_cases(), *skills_cases(), *layout_cases(), *schedule_cases(event), *bound_cases(),
             *two_output_cases(), *signal_cases(args.seed)]
    if args.only is not None:
        cases = [case for case in cases if case.cause in args.only]
    if os.geteuid() != 0 or shutil.which("mount") is None:
        skipped = [case for case in cases if case.full_disk]
        print(f"not root: no disk can be mounted full, {len(skipped)} full-disk cases skipped", file=sys.stderr)
        cases = [case for case in cases if not case.full_disk]
    # The signal cases need the CPUs to themselves for their timing: one at a time, after the others.
    alone = [case for case in cases if case.expect == "signal"]
    together = [case for case in cases if case not in alone]
    outcomes: list[Outcome] = []

    def done(outcome: Outcome) -> None:
        outcomes.append(outcome)
        print(f"\rsweep: {len(outcomes)}/{len(cases)} cases done", end="", file=sys.stderr, flush=True)

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for future in as_completed([pool.submit(run_case, case, sys.executable) for case in together]):
            done(future.result())
    for case in alone:
        done(run_case(case, sys.executable))
    print(file=sys.stderr)
    return report(outcomes, args.json)


def report(outcomes: list[Outcome], json_path: str | None) -> int:
    by_cause: dict[int, list[Outcome]] = {}
    for outcome in outcomes:
        by_cause.setdefault(outcome.case.cause, []).append(outcome)
    print(f"{'cause':>5}  {'cases':>5}  {'clean':>5}  examples")
    for cause in sorted(by_cause):
        group = by_cause[cause]
        print(f"{cause:>5}  {len(group):>5}  {sum(o.clean for o in group):>5}  {group[0].case.name}")
    clean = sum(o.clean for o in outcomes)
    print(f"total  {len(outcomes):>5}  {clean:>5}")
    early = [o for o in outcomes if o.case.expect == "signal" and o.code == -o.case.signum]
    if early:
        print(f"{len(early)} signal case(s) ended by the signal itself in the interpreter's start-up, before "
              f"yumi-cell's first line ran (after {', '.join(f'{o.case.signal_after} s' for o in early)}): no line, "
              f"exit status {', '.join(sorted({str(128 + o.case.signum) for o in early}))} as a shell reports it")
    broken = [o for o in outcomes if not o.clean]
    for outcome in sorted(broken, key=lambda o: (o.case.cause, o.case.name)):
        last = (outcome.stderr.strip().splitlines() or [""])[-1][:160]
        print(f"BROKEN cause {outcome.case.cause}: {outcome.case.name} (exit {outcome.code}, "
              f"{outcome.seconds:.1f} s): {'; '.join(outcome.problems)}\n    stderr: {last}")
    if json_path is not None:
        Path(json_path).write_text(json.dumps([
            {"cause": o.case.cause, "name": o.case.name, "argv": o.case.argv, "exit": o.code,
             "seconds": round(o.seconds, 2), "clean": o.clean, "problems": o.problems, "stderr": o.stderr}
            for o in outcomes], indent=1))
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
