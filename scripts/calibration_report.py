"""Write docs/calibration.md: the simulated robot durations beside thesis table 5.1, what explains the
large differences, and the schedule policy iteration finds with the calibrated table beside thesis
table 5.9.

    PYTHONPATH=. python3 scripts/calibration_report.py                     # calibrate cells 1-6 (minutes)
    PYTHONPATH=. python3 scripts/calibration_report.py --cells 1 --jobs 1  # quick
    PYTHONPATH=. python3 scripts/calibration_report.py --json FILE         # from `yumi-cell calibrate --json`

Run here, the calibration keeps every run's duration, so the report gives each row's spread over the
cells; `yumi-cell calibrate --json` gives only means and variances, so from a FILE the spread is not shown.
"""

import argparse
import json
import shlex
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from cell.agents import BUILDERS
from cell.calibration import (CalibrationRow, calibration_tasks, durations_toml, reference_means, run_calibration,
                              summarise)
from cell.commands import _cell_list
from cell.product import load_product
from cell.skills import ACTIVITIES
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import expected_cycle_time, schedule_steps
from twin.atomic import write_text_atomic
from twin.durations import DurationTable, read_durations, reward_model
from twin.mdp import AssemblyMDP

REPORT = Path(__file__).resolve().parents[1] / "docs" / "calibration.md"
# The shaker: thesis table 5.1 is its reference table.
SHAKER = load_product()
THESIS_DURATIONS = SHAKER.reference
# Differences between the two setups' means above this (s) are explained.
SETUP_NOTED_S = 0.2
# Ratios (simulated / thesis) outside this band are explained below the table.
CLOSE_ENOUGH = (0.75, 1.33)
# What makes our execution of each sub-action longer or shorter than RobotStudio's, from its steps in
# assets/products/shaker/skills.toml and the primitives of cell/skills.py.
EXPLANATIONS = {
    "Place_C1": "ours opens the fingers at the Smart Gripper's 25 mm/s, closes them at that speed until both "
                "touch the cap, squeezes and holds 0.1 s, lifts 12 cm to check the grasp, waits for the cap to "
                "settle in the hand before the last line down, and opens again: about 2 s of finger strokes "
                "and waits besides the arm's moves",
    "Place_C2": "ours carries the cap upright with the suction cup at the datasheet's limits, turned to its "
                "-90° yaw on the way, and its rigid leash simply comes to lie on the small cap; table 4.1 says "
                "the thesis' trajectory is shaped so that the leash lays down on the small cap, which ours "
                "does not need (its leash is rigid geometry) and table 5.1's 9.81 s presumably includes",
    "Press_Leash": "ours is one press with closed fingers (closed on the way there): a guarded line down at "
                   "30 mm/s from 5 mm over the leash, the 25 N held within 10 % for 0.25 s, and back up, after one "
                   "joint move from home",
    "Press_Filter": "a vacuum pick, a place in the cup and a 20 N press with the suction cup",
    "Press_Vortex": "ours is the same three steps as Press_Filter (vacuum pick, place on the filter, a 20 N "
                    "press held 0.25 s), the press straight down from where the place let go (the cup kept out "
                    "1 cm over the vortex); table 5.1 gives Press_Vortex half of Press_Filter's time, which the "
                    "text does not explain",
    "Press_VortexFilter": "the right arm picks the vortex while the left presses the filter, then waits for the "
                          "filter to snap in and the left arm to be home before it places and presses: its time "
                          "holds the left arm's whole sub-action",
    "Press_Glass": "ours pushes the hand press's lever knob down at the arm's own speed for 35 mm of the 55 mm "
                   "it drops before the ram meets the glass, and guarded at 30 mm/s only from there until the "
                   "glass snaps into the foot, slides the glass on its foot 86 mm out from under the ram with the "
                   "suction cup on its side, lets go, takes it again by the rim with the fingers and carries it "
                   "to its cell at AccSet 50 % (held 37 mm off its axis, it would turn in the fingers at full "
                   "accelerations; the empty hand moves at the limits), lowered in from 17 cm over the glasses "
                   "around its cell, turned about its axis where that straight line is quicker: a press, a "
                   "slide, a regrasp and a careful place",
    "Manual_ready": "ours picks the label with the suction cup, places it on the manual beside it and presses "
                    "10 N with the fingers: three short moves at the datasheet's limits",
    "Place_Manual": "ours lets the rolled manual go 7 cm above the glass and it drops in; there is no slow line "
                    "down into the glass",
    "Place_inBox": "ours lowers the arm's accelerations and jerks to 30 % (AccSet) while it carries the shaker "
                   "so that the 19 cm shaker held by its top does not swing (the empty hand's way to it and home "
                   "at the limits), lifts it 17 cm over the glasses still in their warehouse and lowers it 21 cm "
                   "into its slot of the six-slot box, from over the shakers boxed before",
    "Screw_C1": "ours is a hand-off: the left arm lifts the large cap by the vortex, turns it over at AccSet 25 % "
                "and holds it out; the right waits over the hand-off for it, takes it by its floor, waits for the "
                "left to draw back, sets it spout up, picks the small cap and screws it 1.5 turns: one stroke "
                "of the flange over its whole ±229° range at 5 rad/s (1.24 turns), one regrasp and a short "
                "stroke that tightens it; each arm's time holds its waits for the other (the split below)",
}


@dataclass
class ReportRow:
    """One robot row: mean and variance, and the per-run durations when they are known."""

    sub_action: str
    agent: str
    runs: int
    mean: float | None
    var: float | None
    durations: list[float] = field(default_factory=list)
    failures: list[dict[str, object]] = field(default_factory=list)
    # The mean from each kind of setup that ran (cell/calibration.py: the human's and the robots' WIPs).
    setup_means: dict[str, float | None] = field(default_factory=dict)
    # Where the mean's time went, by cell.skills.ACTIVITIES (s): counted tick by tick in the simulation.
    split: dict[str, float] | None = None


def rows_from_calibration(rows: list[CalibrationRow]) -> list[ReportRow]:
    return [ReportRow(r.sub_action, r.agent, r.runs, r.mean, r.var, list(r.durations), r.failures, r.setup_means(),
                      r.split_means()) for r in rows]


def rows_from_json(path: Path) -> list[ReportRow]:
    document = json.loads(path.read_text(encoding="utf-8"))
    return [ReportRow(r["sub_action"], r["agent"], r["runs"], r["mean"], r["var"], [], r["failures"],
                      {builder: setup["mean"] for builder, setup in r["by_setup"].items()}, r.get("split"))
            for r in document["rows"]]


def calibrated_table(rows: list[ReportRow]) -> tuple[DurationTable, list[tuple[str, str]]]:
    """The table the calibration writes (`durations_toml`), and the robot rows that had no success
    and so take thesis table 5.1's duration here (the MDP needs every one)."""
    calibration_rows = [CalibrationRow(r.sub_action, r.agent, durations=list(r.durations), runs=r.runs)
                        for r in rows]
    for row, calibration_row in zip(rows, calibration_rows):
        if not row.durations and row.mean is not None:
            # From a JSON file: two durations with the file's mean and variance stand for the runs.
            spread = (row.var / 2) ** 0.5
            calibration_row.durations = [row.mean - spread, row.mean + spread]
    text = durations_toml(calibration_rows, read_durations(SHAKER.human), "calibration report")
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "calibrated.toml"
        path.write_text(text, encoding="utf-8")
        table = read_durations(path)
    thesis = read_durations(THESIS_DURATIONS)
    missing = [key for key in thesis.entries if key not in table.entries]
    entries = {**table.entries, **{key: thesis.entries[key] for key in missing}}
    return DurationTable("calibrated", entries), missing


def _differences(ours: list[tuple[str, ...]], thesis: list[tuple[str, ...]]) -> str:
    steps = [str(k + 1) for k in range(max(len(ours), len(thesis)))
             if k >= len(ours) or k >= len(thesis) or ours[k] != thesis[k]]
    return "The schedules are the same." if not steps else f"The schedules differ at step(s) {', '.join(steps)}."


def schedule_section(mdp: AssemblyMDP, table: DurationTable) -> list[str]:
    rewards = reward_model(mdp, table)
    optimum = reference_optimum(mdp, rewards)
    ours = [tuple(step[agent] for agent in mdp.sub_agents) for step in schedule_steps(mdp, optimum.path)]
    # Table 5.9 is policy iteration's schedule at table 5.1's durations (tests/test_scheduler_plan.py).
    thesis_rewards = reward_model(mdp, read_durations(THESIS_DURATIONS))
    thesis_path = reference_optimum(mdp, thesis_rewards).path
    table_5_9 = [tuple(step[agent] for agent in mdp.sub_agents) for step in schedule_steps(mdp, thesis_path)]
    agents = " | ".join(mdp.sub_agents)
    lines = [f"| Order | {agents} | s | | {agents} | s |",
             "|---:|" + "---|" * len(mdp.sub_agents) + "---:|---|" + "---|" * len(mdp.sub_agents) + "---:|"]
    for order in range(max(len(ours), len(table_5_9))):
        left = (list(ours[order]) + [f"{rewards.expected_duration[optimum.path[order]]:.2f}"]
                if order < len(ours) else [""] * (len(mdp.sub_agents) + 1))
        right = (list(table_5_9[order]) + [f"{thesis_rewards.expected_duration[thesis_path[order]]:.2f}"]
                 if order < len(table_5_9) else [""] * (len(mdp.sub_agents) + 1))
        lines.append(f"| {order + 1} | " + " | ".join(left) + " | | " + " | ".join(right) + " |")
    lines += ["", f"Expected cycle time: {optimum.cycle_time:.2f} s with the calibrated table; table 5.9's "
                  f"schedule takes {expected_cycle_time(thesis_path, thesis_rewards):.2f} s at table 5.1's "
                  f"durations and {expected_cycle_time(thesis_path, rewards):.2f} s at the calibrated ones.",
              _differences(ours, table_5_9)]
    return lines


# What the two kinds of setup are, and why their numbers differ where they do.
SETUPS = """Each robot sub-action runs from the WIP the workflow needs, built two ways: by the human,
kinematically (every piece on the way carried to exactly where its result says, an ideal setup),
and by the robots in physics, as a played schedule builds it (each step of the same path by the
workflow's action that gives the arms the most of it; the human's sub-actions stay kinematic). A
sub-action whose WIP no arm builds (the first ones) runs once. The table's rows are the mean over
both. The robots leave pieces where their skills put them: within each result's tolerance, not
exactly on it (a glass on its foot anywhere in its 86 mm pocket), and what they built settles as it
would in a playback. A skill that needs the ideal setup fails here from the robots' WIP."""


# What makes a row's robot-built runs longer or shorter than its human-built ones, where it differs.
SETUP_EXPLANATIONS = {
    "Place_inBox": "the robots' Screw_C1 leaves the upper part turned 4–8° from where the human's "
                   "kinematic one does; the left arm takes the shaker by its small cap at a yaw from the "
                   "large cap's leash (so that it holds the shaker the same way), but in cell 2 IK finds "
                   "that grasp only by way of a pose turned about the tool's axis and the arm takes a "
                   "longer route there (8.63 s against 6.74 s from the human's WIP)",
    "Screw_C1": "one run: in cell 5, from the robots' WIP, the small cap slips in the fingers on the first "
                "stroke (0.30 of a turn for the flange's 436°, measured in that run) and takes more strokes "
                "(18.3 s); the other robot-built runs take about 11.6 s, as the human-built ones do. Why "
                "it slips there is not found yet",
}


def setup_differences(rows: list[ReportRow]) -> list[str]:
    """The rows whose means from the two setups differ, the largest first."""
    both = [(row, row.setup_means["robot"] - row.setup_means["human"]) for row in rows
            if row.setup_means.get("robot") is not None and row.setup_means.get("human") is not None]
    if not both:
        return ["No row ran from both setups."]
    both.sort(key=lambda item: -abs(item[1]))
    lines = [f"Robot-built minus human-built mean, {len(both)} rows that ran from both: "
             + ", ".join(f"{row.sub_action} ({row.agent}) {difference:+.3f} s" for row, difference in both) + "."]
    largest = max(abs(d) / row.setup_means["human"] for row, d in both)
    lines += ["", f"The largest difference is {100 * largest:.1f} % of its row's human-built mean.", ""]
    lines += [f"- **{row.sub_action}** ({row.agent}, {difference:+.2f} s): "
              f"{SETUP_EXPLANATIONS.get(row.sub_action, 'no explanation written yet')}."
              for row, difference in both if abs(difference) >= SETUP_NOTED_S]
    return lines


# What each column of the time split holds (cell/skills.py counts every control tick of an arm's
# sub-action in one of them).
ACTIVITY_HEADINGS = {
    "moving": "At the limits s", "slowed": "Slowed s", "dwelling": "Dwelling s", "waiting": "Waiting s",
    "regrasp": "Regrasps s",
}
SPLIT_TEXT = """Each row's mean split by what the arm did in each control tick of the simulation (`cell/skills.py`
counts them as they run; the columns add up to the mean): moving at the arm's limits (planned moves
and lines at full accelerations, with the fingers or the cup at work on the way); moving slowed (an
AccSet below 100 %, a press's guarded approach at 30 mm/s, the screwing wrist's strokes at 5 rad/s);
dwelling (the fingers opening and closing or the cup extending where the arm stands, the vacuum
sealing and decaying, a press holding its force, a piece settling in the hand); waiting for the
other arm (a hand-off); and a screwing's regrasps (turning back over the let-go piece and taking
it again)."""


def split_section(rows: list[ReportRow]) -> list[str]:
    """The time split of every row that recorded one."""
    split_rows = [row for row in rows if row.split]
    if not split_rows:
        return ["No row recorded its time split."]
    lines = [SPLIT_TEXT, "",
             "| Sub-action | Arm | Mean s | " + " | ".join(ACTIVITY_HEADINGS[a] for a in ACTIVITIES) + " |",
             "|---|---|---:|" + "---:|" * len(ACTIVITIES)]
    for row in split_rows:
        lines.append(f"| {row.sub_action} | {row.agent} | {sum(row.split.values()):.2f} | "
                     + " | ".join(f"{row.split.get(a, 0.0):.2f}" for a in ACTIVITIES) + " |")
    return lines


def report(rows: list[ReportRow], facts: str, command: str) -> str:
    thesis = reference_means(THESIS_DURATIONS)
    lines = ["# Duration calibration", "",
             "The robot sub-actions of the shaker executed in physics (`yumi-cell calibrate`), against thesis "
             "table 5.1 (RobotStudio). Written by `scripts/calibration_report.py`:", "",
             f"    {command}", "", facts, "",
             "| Sub-action | Arm | Runs | OK | Mean s | Var s² | Min–max s | Human-built s | Robot-built s | "
             "Thesis s | Ratio |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    explained = []
    for row in rows:
        reference = thesis.get((row.sub_action, row.agent))
        ok = len(row.durations) if row.durations else row.runs - len(row.failures)
        spread = f"{min(row.durations):.2f}–{max(row.durations):.2f}" if row.durations else "–"
        mean = f"{row.mean:.2f}" if row.mean is not None else "–"
        var = f"{row.var:.4f}" if row.var is not None else "–"
        ratio = row.mean / reference if row.mean is not None and reference else None
        by_setup = " | ".join(f"{row.setup_means[b]:.2f}" if row.setup_means.get(b) is not None else "–"
                              for b in BUILDERS)
        lines.append(f"| {row.sub_action} | {row.agent} | {row.runs} | {ok} | {mean} | {var} | {spread} | {by_setup} | "
                     f"{reference if reference is not None else '–'} | {f'{ratio:.2f}' if ratio else '–'} |")
        if ratio is not None and not CLOSE_ENOUGH[0] <= ratio <= CLOSE_ENOUGH[1]:
            explained.append(f"- **{row.sub_action}** ({row.agent}, {ratio:.2f}×): "
                             f"{EXPLANATIONS.get(row.sub_action, 'no explanation written yet')}.")
        for failure in row.failures:
            explained.append(f"- **{row.sub_action}** ({row.agent}) failed in cell {failure['cell']}, from the "
                             f"{failure['setup']}-built WIP: {failure['cause']}"
                             + (f" ({failure['detail']})" if failure.get("detail") else ""))
    lines += ["", f"## Large differences (ratio outside {CLOSE_ENOUGH[0]}–{CLOSE_ENOUGH[1]}) and failures", "",
              *(explained or ["None."])]
    lines += ["", "## Where the time goes", "", *split_section(rows)]
    lines += ["", "## The two kinds of setup", "", SETUPS, "", *setup_differences(rows)]
    mdp = SHAKER.mdp
    table, missing = calibrated_table(rows)
    lines += ["", "## Schedule", "",
              "Policy iteration's optimum with the calibrated table (left) beside thesis table 5.9 (right).", ""]
    if missing:
        lines += ["Rows without a successful run take table 5.1's duration here: "
                  + ", ".join(f"{name} ({agent})" for name, agent in missing) + ".", ""]
    lines += schedule_section(mdp, table)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", type=Path, metavar="FILE", help="read `yumi-cell calibrate --json` output")
    parser.add_argument("--cells", type=_cell_list, default=list(range(1, SHAKER.layout.max_products + 1)),
                        metavar="LIST")
    parser.add_argument("--runs-per-cell", type=int, default=1, metavar="N")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=REPORT)
    args = parser.parse_args(argv)
    command = "PYTHONPATH=. python3 scripts/calibration_report.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    if args.json is not None:
        rows = rows_from_json(args.json)
        facts = (f"Rows read from `{args.json}` (written by `yumi-cell calibrate --json`; its cells, runs and "
                 f"seed are those of that command). Per-run durations are not in that file: no spread.")
    else:
        tasks = calibration_tasks(SHAKER.mdp, SHAKER.agents, SHAKER.skills.robot_runs(), args.cells,
                                  args.runs_per_cell, (0.0, 0.0), args.seed)
        results, _ = run_calibration(SHAKER.layout, SHAKER.agents, SHAKER.skills, tasks, args.jobs)
        rows = rows_from_calibration(summarise(results))
        facts = (f"Cells {','.join(map(str, args.cells))}, {args.runs_per_cell} run(s) per cell, no perturbation, "
                 f"seed {args.seed}; the product folder `assets/products/shaker/` in the cell of "
                 f"`assets/cell/cell.toml`.")
    write_text_atomic(args.out, report(rows, facts, command.strip()))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
