"""`yumi-cell reach` and `yumi-cell scene`: the cell's sub-commands.

MuJoCo, mink and rerun are imported inside the handlers, so that other sub-commands start fast.
"""

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from twin.commands import add_seed_argument
from twin.errors import YumiCellError
from twin.json_output import json_text
from twin.parallel import add_ray_argument

if TYPE_CHECKING:
    from cell.layout import Layout

SCENE_MJCF_NAME = "yumi_cell.xml"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the cell's sub-commands to the `yumi-cell` parser."""
    reach = subparsers.add_parser(
        "reach", help="check that each arm reaches every element it uses (mink IK in the MuJoCo cell)")
    reach.add_argument("--layout", type=Path, default=None, help="cell layout file (default: assets/cell/layout.toml)")
    reach.add_argument("--json", action="store_true", help="print the results as a JSON list")
    reach.set_defaults(func=run_reach)

    scene = subparsers.add_parser("scene", help="export the composed cell: a rerun recording and/or MJCF")
    scene.add_argument("--layout", type=Path, default=None, help="cell layout file (default: assets/cell/layout.toml)")
    # Kept as strings: Path("") would turn an empty argument into the current directory.
    scene.add_argument("--rrd", metavar="FILE", help="write the static cell to this rerun recording")
    scene.add_argument("--mjcf", metavar="DIR", help=f"write the scene as DIR/{SCENE_MJCF_NAME}")
    scene.set_defaults(func=run_scene)

    calibrate = subparsers.add_parser(
        "calibrate", help="execute every robot sub-action in physics in each warehouse cell and write "
                          "the simulated durations as a durations table")
    calibrate.add_argument("--layout", type=Path, default=None, help="cell layout file (default: assets/cell/layout.toml)")
    calibrate.add_argument("--skills", type=Path, default=None,
                           help="sub-actions as data (default: assets/skills/shaker.toml)")
    calibrate.add_argument("--workflow", type=Path, default=None,
                           help="the workflow whose WIPs the runs start from (default: assets/workflows/shaker.drawio)")
    calibrate.add_argument("--cells", type=_cell_list, default=None, metavar="LIST",
                           help="warehouse cells (products) to run in, e.g. 1,3-6 (default: all 6)")
    calibrate.add_argument("--runs-per-cell", type=_positive_int, default=1, metavar="N")
    calibrate.add_argument("--perturb", type=float, nargs=2, default=(0.0, 0.0), metavar=("MM", "DEG"),
                           help="move each piece up to MM in the table plane and turn it up to DEG in its cell")
    add_seed_argument(calibrate, "the perturbations")
    calibrate.add_argument("--jobs", type=_positive_int, default=1, help="worker processes")
    calibrate.add_argument("--human", type=Path, default=None,
                           help="human durations copied into the table (default: assets/durations/human.toml)")
    calibrate.add_argument("--out", default=None, metavar="TOML", help="write the durations table here")
    calibrate.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    add_ray_argument(calibrate)
    calibrate.add_argument("--rrd", default=None, metavar="FILE", help="record every run")
    calibrate.set_defaults(func=run_calibrate)


def _layout(args: argparse.Namespace) -> "Layout":
    from cell.layout import DEFAULT_LAYOUT, load_layout

    return load_layout(args.layout or DEFAULT_LAYOUT)


def run_reach(args: argparse.Namespace) -> int:
    """Solve every target; exit 0 when all pass, 1 otherwise."""
    from cell.reach import check_reach

    results = check_reach(_layout(args))
    if args.json:
        print(json_text([result.as_dict() for result in results], indent=2))
    else:
        print(f"{'arm':<6}{'target':<18}{'pos err mm':>11}{'ori err deg':>12}{'margin deg':>11}"
              f"{'collisions':>11}  result")
        for r in results:
            verdict = "pass" if r.passed else "FAIL " + "; ".join(r.collisions)
            print(f"{r.arm:<6}{r.target:<18}{r.position_error_mm:>11.3f}{r.orientation_error_deg:>12.3f}"
                  f"{r.joint_margin_deg:>11.1f}{len(r.collisions):>11}  {verdict}")
        print(f"{sum(r.passed for r in results)}/{len(results)} targets pass")
    return 0 if all(r.passed for r in results) else 1


def run_scene(args: argparse.Namespace) -> int:
    """Write the static cell at `home` to a rerun recording and/or MJCF for MuJoCo's viewer; both or
    neither."""
    if args.rrd is None and args.mjcf is None:
        raise YumiCellError("nothing to write; give --rrd FILE and/or --mjcf DIR")
    import mujoco

    from cell.scene import ROBOT_XML, build_scene_spec, compile_scene_spec
    from twin.atomic import atomic_outputs, refuse_empty_path, validate_output

    layout = _layout(args)
    inputs = [layout.path, ROBOT_XML]
    outputs = {}
    if args.mjcf is not None:
        refuse_empty_path(args.mjcf, "--mjcf")
        outputs["mjcf"] = Path(args.mjcf) / SCENE_MJCF_NAME
    if args.rrd is not None:
        outputs["rrd"] = args.rrd
    for option, path in outputs.items():
        validate_output(path, inputs, f"--{option}")

    spec = build_scene_spec(layout)
    model = compile_scene_spec(spec, layout)
    with atomic_outputs(list(outputs.values()), inputs) as pending:
        files = dict(zip(outputs, pending))
        if "mjcf" in files:
            files["mjcf"].write_text(spec.to_xml())
        if "rrd" in files:
            from cell.rerun_scene import write_scene_recording

            data = mujoco.MjData(model)
            mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
            mujoco.mj_forward(model, data)
            logged = write_scene_recording(model, data, files["rrd"])
    if "mjcf" in outputs:
        print(f"wrote {outputs['mjcf']}")
    if "rrd" in outputs:
        print(f"wrote {outputs['rrd']} ({logged} geoms)")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _cell_list(text: str) -> list[int]:
    """`1,3-5` → [1, 3, 4, 5]: warehouse cells 1 to 6."""
    cells: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            cells.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected cells like 1,3-6, got {text!r}") from None
    if not cells or any(not 1 <= c <= 6 for c in cells):
        raise argparse.ArgumentTypeError(f"cells are 1 to 6 (thesis §4.3), got {text!r}")
    return sorted(set(cells))


def run_calibrate(args: argparse.Namespace) -> int:
    """Calibrate; exit 0 when every run succeeded, 1 when some failed (the table is written anyway)."""
    import tempfile

    from cell.calibration import (DEFAULT_HUMAN, DEFAULT_WORKFLOW, calibration_tasks, durations_toml,
                                  run_calibration, summarise, thesis_means)
    from cell.subactions import DEFAULT_SKILLS, load_skills
    from twin.atomic import atomic_outputs, validate_output
    from twin.rrd import merge_recordings
    from twin.durations import read_durations
    from twin.mdp import compile_workflow

    mm, deg = args.perturb
    if not (0 <= mm <= 20 and 0 <= deg <= 45):
        raise YumiCellError(f"--perturb takes 0-20 mm and 0-45 degrees, got {mm} {deg}")
    layout = _layout(args)
    book = load_skills(args.skills or DEFAULT_SKILLS)
    mdp = compile_workflow(args.workflow or DEFAULT_WORKFLOW)
    human = read_durations(args.human or DEFAULT_HUMAN)
    cells = args.cells or list(range(1, 7))
    tasks = calibration_tasks(mdp, book, cells, args.runs_per_cell, (mm, deg), args.seed)
    inputs = [p for p in (args.layout, args.skills, args.workflow, args.human) if p is not None]
    outputs = [p for p in (args.out, args.rrd) if p is not None]
    for path in outputs:
        validate_output(path, inputs)
    with tempfile.TemporaryDirectory(prefix="yumi-cell-calibration-") as parts:
        results, wall_time = run_calibration(layout, book, tasks, args.jobs, parts if args.rrd is not None else None)
        rows = summarise(results)
        header = (f"Robot durations simulated by `yumi-cell calibrate` in cells {','.join(map(str, cells))}, "
                  f"{args.runs_per_cell} run(s) each, perturbation {mm} mm {deg} deg, seed {args.seed}.\n"
                  f"Human rows from {args.human or DEFAULT_HUMAN.relative_to(DEFAULT_HUMAN.parents[2])}.")
        unmeasured = [f"{r.sub_action} ({r.agent})" for r in rows if r.mean is None]
        if args.out is not None and unmeasured:
            # A table without these rows is one `plan` refuses: better none than an unusable one.
            print(f"yumi-cell calibrate: not writing {args.out}: no successful run of {', '.join(unmeasured)}",
                  file=sys.stderr)
            outputs.remove(args.out)
            args.out = None
        with atomic_outputs(outputs, inputs) as pending:
            for path, output in zip(outputs, pending):
                if path is args.out:
                    output.write_text(durations_toml(rows, human, header))
                else:
                    merge_recordings(sorted(Path(parts).glob("run-*.rrd")), output)
    sim_time = sum(r.sim_time for r in results)
    thesis = thesis_means()
    if args.json:
        print(json_text({
            "rows": [{"sub_action": r.sub_action, "agent": r.agent, "runs": r.runs,
                      "successes": len(r.durations), "mean": r.mean, "var": r.var,
                      "thesis_mean": thesis.get((r.sub_action, r.agent)),
                      "failures": r.failures}
                     for r in rows],
            "sim_time": sim_time, "wall_time": wall_time, "out": args.out,
        }))
    else:
        print(f"{'sub-action':<20}{'agent':<7}{'runs':>5}{'ok':>4}{'mean s':>9}{'var s2':>10}"
              f"{'thesis s':>10}{'ratio':>7}")
        for r in rows:
            reference = thesis.get((r.sub_action, r.agent))
            mean = f"{r.mean:9.3f}" if r.mean is not None else f"{'-':>9}"
            var = f"{r.var:10.5f}" if r.var is not None else f"{'-':>10}"
            ratio = f"{r.mean / reference:7.2f}" if r.mean is not None and reference else f"{'-':>7}"
            print(f"{r.sub_action:<20}{r.agent:<7}{r.runs:>5}{len(r.durations):>4}{mean}{var}"
                  f"{reference if reference is not None else '-':>10}{ratio}")
            for f in r.failures:
                print(f"    cell {f['cell']} run {f['run'] + 1}: {f['cause']}: {f['detail']}")
        print(f"simulated {sim_time:.1f} s in {wall_time:.1f} s wall ({sim_time / wall_time:.1f}x real time)")
        if args.out:
            print(f"durations written to {args.out}")
        if args.rrd:
            print(f"recording written to {args.rrd}")
    return 0 if all(not r.failures for r in rows) else 1
