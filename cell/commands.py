"""`yumi-cell reach` and `yumi-cell scene`: the cell's sub-commands.

MuJoCo, mink and rerun are imported inside the handlers, so that other sub-commands start fast.
"""

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from twin.errors import YumiCellError
from twin.json_output import json_text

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
