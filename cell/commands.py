"""`yumi-cell reach` and `yumi-cell scene`: the cell's sub-commands.

MuJoCo, mink and rerun are imported inside the handlers, so that other sub-commands start fast.
"""

import argparse
import sys
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from twin.commands import add_seed_argument, warn_ignored_pages
from twin.mdp import DEFAULT_MAX_STATES
from twin.errors import YumiCellError
from twin.json_output import json_text
from twin.parallel import MAX_JOBS, add_ray_argument
from twin.products import add_product_argument

from cell.agents import BUILDERS

if TYPE_CHECKING:
    from cell.product import Product

SCENE_MJCF_NAME = "yumi_cell.xml"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the cell's sub-commands to the `yumi-cell` parser."""
    reach = subparsers.add_parser(
        "reach", help="check that each arm reaches every element it uses (mink IK in the MuJoCo cell)")
    add_product_arguments(reach)
    reach.add_argument("--json", action="store_true", help="print the results as a JSON list")
    reach.set_defaults(func=run_reach)

    scene = subparsers.add_parser("scene", help="export the composed cell: a rerun recording and/or MJCF")
    add_product_arguments(scene)
    # Kept as strings: Path("") would turn an empty argument into the current directory.
    scene.add_argument("--rrd", metavar="FILE", help="write the static cell to this rerun recording")
    scene.add_argument("--mjcf", metavar="DIR", help=f"write the scene as DIR/{SCENE_MJCF_NAME}")
    scene.set_defaults(func=run_scene)

    calibrate = subparsers.add_parser(
        "calibrate", help="execute every robot sub-action in physics in each warehouse cell and write "
                          "the simulated durations as a durations table")
    add_product_arguments(calibrate, skills=True)
    calibrate.add_argument("--workflow", type=Path, default=None,
                           help="the workflow whose WIPs the runs start from (default: the product's)")
    calibrate.add_argument("--cells", type=_cell_list, default=None, metavar="LIST",
                           help="warehouse cells (products) to run in, e.g. 1,3-6 (default: every cell)")
    calibrate.add_argument("--sub-actions", type=_name_list, default=None, metavar="LIST",
                           help="only these robot sub-actions of the skills file, comma-separated (default: every one)")
    calibrate.add_argument("--runs-per-cell", type=lambda text: _bounded_int(text, MAX_RUNS_PER_CELL), default=1,
                           metavar="N", help=f"runs of each sub-action in each cell (default 1, at most {MAX_RUNS_PER_CELL})")
    calibrate.add_argument("--setup", choices=("both", *BUILDERS), default="both",
                           help="who builds the WIP each run starts from: the human kinematically, the robots "
                                "in physics where the workflow lets them (as a played schedule does), or both "
                                "(default; the table's rows over both)")
    calibrate.add_argument("--perturb", type=float, nargs=2, default=(0.0, 0.0), metavar=("MM", "DEG"),
                           help="move each piece up to MM in the table plane and turn it up to DEG in its cell")
    add_seed_argument(calibrate, "the perturbations")
    calibrate.add_argument("--jobs", type=lambda text: _bounded_int(text, MAX_JOBS), default=1, metavar="J",
                           help=f"worker processes (default 1, at most {MAX_JOBS})")
    calibrate.add_argument("--human", type=Path, default=None,
                           help="human durations copied into the table (default: the product's human.toml)")
    calibrate.add_argument("--out", default=None, metavar="TOML", help="write the durations table here")
    calibrate.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    add_ray_argument(calibrate)
    calibrate.add_argument("--rrd", default=None, metavar="FILE", help="record every run")
    calibrate.set_defaults(func=run_calibrate)


def add_product_arguments(parser: argparse.ArgumentParser, skills: bool = False, product: bool = True) -> None:
    """`--product` (unless the parser has it) and the files of a product a physics command may override."""
    if product:
        add_product_argument(parser)
    parser.add_argument("--layout", type=Path, default=None,
                        help="the product file: pieces, warehouses, fixtures, attachments (default: the product's)")
    if skills:
        parser.add_argument("--skills", type=Path, default=None,
                            help="the sub-actions as data (default: the product's skills.toml)")


def load_product_of(args: argparse.Namespace) -> "Product":
    """The product the arguments name, every file of it read and checked before any simulation."""
    from cell.product import load_product

    product = load_product(args.product, layout=args.layout, skills=getattr(args, "skills", None),
                           workflow=getattr(args, "workflow", None), human=getattr(args, "human", None),
                           page=getattr(args, "page", None),
                           max_states=getattr(args, "max_states", DEFAULT_MAX_STATES))
    warn_ignored_pages(args, product.mdp)
    return product


def run_reach(args: argparse.Namespace) -> int:
    """Solve every target; exit 0 when all pass, 1 otherwise."""
    from cell.reach import check_reach

    results = check_reach(load_product_of(args).layout)
    if args.json:
        print(json_text([result.as_dict() for result in results], indent=2))
    else:
        print(f"{'arm':<6}{'target':<30}{'pos err mm':>11}{'ori err deg':>12}{'margin deg':>11}"
              f"{'collisions':>11}  result")
        for r in results:
            verdict = "pass" if r.passed else "FAIL " + "; ".join(r.collisions)
            print(f"{r.arm:<6}{r.target:<30}{r.position_error_mm:>11.3f}{r.orientation_error_deg:>12.3f}"
                  f"{r.joint_margin_deg:>11.1f}{len(r.collisions):>11}  {verdict}")
        print(f"{sum(r.passed for r in results)}/{len(results)} targets pass")
    return 0 if all(r.passed for r in results) else 1


def run_scene(args: argparse.Namespace) -> int:
    """Write the static cell at `home` to a rerun recording and/or MJCF for MuJoCo's viewer; both or
    neither."""
    if args.rrd is None and args.mjcf is None:
        raise YumiCellError("nothing to write; give --rrd FILE and/or --mjcf DIR")
    import mujoco

    from cell.product import load_scene_of, scene_inputs
    from cell.scene import build_scene_spec, compile_scene_spec
    from twin.atomic import atomic_outputs, refuse_empty_path, validate_outputs

    # The scene needs no skills: a product's layout can be looked at before its skills are written.
    _, layout, mdp, agents = load_scene_of(args.product, layout=args.layout)
    inputs = scene_inputs(layout, mdp)
    if args.mjcf is not None:
        refuse_empty_path(args.mjcf, "--mjcf")
    requested = {"mjcf": Path(args.mjcf) / SCENE_MJCF_NAME if args.mjcf is not None else None, "rrd": args.rrd}
    validate_outputs({f"--{name}": path for name, path in requested.items()}, inputs)
    outputs = {name: path for name, path in requested.items() if path is not None}

    spec = build_scene_spec(layout, human_hands=agents.hands)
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


# Bounds of calibrate's counts, checked before any work (its --jobs: the executor's MAX_JOBS). A
# run is seconds of wall time: 1000 runs of each sub-action in each cell is days of computing, far
# past what a mean and variance need; a warehouse of more than 10 000 cells is no cell's.
MAX_RUNS_PER_CELL = 1000
MAX_CELL_NUMBER = 10_000


def _bounded_int(text: str, high: int) -> int:
    """A whole number from 1 to `high`, for argparse."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not 1 <= value <= high:
        raise argparse.ArgumentTypeError(f"expected a whole number from 1 to {high}, got {text!r}")
    return value


def _cell_list(text: str) -> list[int]:
    """`1,3-5` → [1, 3, 4, 5]: warehouse cells from 1 (the product's warehouses bound them)."""
    cells: set[int] = set()
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            first, last = _bounded_int(low, MAX_CELL_NUMBER), _bounded_int(high if dash else low, MAX_CELL_NUMBER)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected cells numbered from 1 to {MAX_CELL_NUMBER}, like 1,3-6; "
                                             f"got {part!r} in {text!r}") from None
        if last < first:
            raise argparse.ArgumentTypeError(f"the range {part!r} runs backwards; write {last}-{first}")
        cells.update(range(first, last + 1))
    return sorted(cells)


def _name_list(text: str) -> list[str]:
    """`A,B` → ["A", "B"]; an empty name (`A,,B`, a trailing comma) is refused, not dropped."""
    names = [name.strip() for name in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected names separated by commas, got {text!r}")
    return names


def real_time(sim_time: float, wall_time: float) -> str:
    """The last line of a physics command: how much it simulated, in how much wall time."""
    return f"simulated {sim_time:.1f} s in {wall_time:.1f} s wall ({sim_time / max(wall_time, 1e-9):.1f}x real time)"


def _shown(path: Path) -> str:
    """A path as the user would write it: relative to the current folder where it is under it."""
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def run_calibrate(args: argparse.Namespace) -> int:
    """Calibrate; exit 0 when every run succeeded, 1 when some failed (the table is written anyway)."""
    from cell.calibration import (calibration_tasks, durations_toml, reference_means, run_calibration, summarise,
                                  write_summary)
    from cell.layout import nearest
    from twin.atomic import atomic_outputs, validate_outputs
    from twin.rrd import merge_recordings, recording_parts
    from twin.durations import check_coverage, human_agents, read_durations

    mm, deg = args.perturb
    if not (0 <= mm <= 20 and 0 <= deg <= 45):
        raise YumiCellError(f"--perturb takes 0-20 mm and 0-45 degrees, got {mm} {deg}")
    product = load_product_of(args)
    layout, book, mdp = product.layout, product.skills, product.mdp
    human = read_durations(product.human)
    # Checked here, not by `plan` after the whole calibration: the table copies these rows as they are.
    check_coverage(mdp, human, human_agents(mdp), "human")
    cells = args.cells or list(range(1, layout.max_products + 1))
    if max(cells) > layout.max_products:
        raise YumiCellError(f"--cells: the product {product.files.name} has {layout.max_products} cells (its "
                            f"warehouses and the box's slots), got cell {max(cells)}")
    runs = book.robot_runs()
    names = [name for name, _ in runs]
    for name in args.sub_actions or ():
        if name not in names:
            raise YumiCellError(f"--sub-actions: {product.skills.source} has no robot sub-action {name} "
                                f"{nearest(name, set(names))}")
    if args.sub_actions:
        runs = [(name, agents) for name, agents in runs if name in args.sub_actions]
    tasks = calibration_tasks(mdp, product.agents, runs, cells, args.runs_per_cell, (mm, deg), args.seed,
                              BUILDERS if args.setup == "both" else (args.setup,))
    inputs = product.inputs
    outputs = validate_outputs({"--out": args.out, "--rrd": args.rrd}, inputs)
    with recording_parts(args.rrd) if args.rrd is not None else nullcontext() as parts:
        results, wall_time = run_calibration(layout, product.agents, book, tasks, args.jobs, parts)
        rows = summarise(results)
        setups = {"both": "WIPs built by the human and by the robots", "human": "WIPs built by the human",
                  "robot": "WIPs built by the robots"}[args.setup]
        header = (f"Robot durations of the {product.files.name} simulated by `yumi-cell calibrate` in cells "
                  f"{','.join(map(str, cells))}, {args.runs_per_cell} run(s) each from {setups}, perturbation "
                  f"{mm} mm {deg} deg, seed {args.seed}.\nHuman rows from {_shown(product.human)}.")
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
                    write_summary(parts, results)
                    merge_recordings(parts.paths(), output)
    sim_time = sum(r.sim_time for r in results)
    # The reference columns only where the product has a reference table (the shaker's: thesis 5.1).
    reference = reference_means(product.reference) if product.reference is not None else None
    if args.json:
        print(json_text({
            "rows": [{"sub_action": r.sub_action, "agent": r.agent, "runs": r.runs,
                      "successes": len(r.durations), "mean": r.mean, "var": r.var, "failures": r.failures,
                      "by_setup": {builder: {"runs": r.runs_by_setup[builder],
                                             "successes": len(r.by_setup.get(builder, [])), "mean": mean}
                                   for builder, mean in r.setup_means().items()},
                      # Where the mean's time went (cell.skills.ACTIVITIES), from the simulated ticks.
                      "split": r.split_means(),
                      **({"reference_mean": reference.get((r.sub_action, r.agent))} if reference is not None else {})}
                     for r in rows],
            "sim_time": sim_time, "wall_time": wall_time, "out": args.out,
        }))
    else:
        print(f"{'sub-action':<20}{'agent':<7}{'runs':>5}{'ok':>4}{'mean s':>9}{'var s2':>10}"
              f"{'human-built s':>15}{'robot-built s':>15}"
              + (f"{'reference s':>12}{'ratio':>7}" if reference is not None else ""))
        for r in rows:
            mean = f"{r.mean:9.3f}" if r.mean is not None else f"{'-':>9}"
            var = f"{r.var:10.5f}" if r.var is not None else f"{'-':>10}"
            by_setup = r.setup_means()
            columns = "".join(f"{by_setup[b]:15.3f}" if by_setup.get(b) is not None else f"{'-':>15}"
                              for b in BUILDERS)
            if reference is not None:
                expected = reference.get((r.sub_action, r.agent))
                ratio = f"{r.mean / expected:7.2f}" if r.mean is not None and expected else f"{'-':>7}"
                columns += f"{expected if expected is not None else '-':>12}{ratio}"
            print(f"{r.sub_action:<20}{r.agent:<7}{r.runs:>5}{len(r.durations):>4}{mean}{var}{columns}")
            for f in r.failures:
                print(f"    cell {f['cell']} run {f['run'] + 1} ({f['setup']}-built): {f['cause']}: {f['detail']}")
        print(real_time(sim_time, wall_time))
        if args.out:
            print(f"durations written to {args.out}")
        if args.rrd:
            print(f"recording written to {args.rrd}")
    return 0 if all(not r.failures for r in rows) else 1
