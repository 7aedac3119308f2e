"""A picture of a product in the cell: the robot at home and product 1 built by the human's
kinematic setup up to (not including) one sub-action, rendered offscreen by MuJoCo from a fixed
camera on the table, written as a PNG (the picture in a product's README).

    python3 scripts/render_product.py --product bracket --out assets/products/bracket/cell.png
    python3 scripts/render_product.py --before Place_inBox --out /tmp/shaker.png   # the shaker, assembled

Without a display MuJoCo renders with EGL (`MUJOCO_GL=egl`, set here unless given; Mesa's llvmpipe
renders a frame in a fraction of a second). The PNG is written by matplotlib (the `plots` extra).
"""

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported

import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402

from cell.calibration import SETTLE_SECONDS, SETUP_SECONDS_PER_SUB_ACTION, human_setup  # noqa: E402
from cell.executor import execute_step  # noqa: E402
from cell.product import load_product  # noqa: E402
from cell.simulation import CellSim  # noqa: E402
from twin.atomic import atomic_outputs  # noqa: E402
from twin.mdp import WAIT  # noqa: E402

# Looking at the robot across the table from the human's side, the warehouses, fixtures and box in frame.
CAMERA = {"lookat": (0.42, 0.05, 0.80), "distance": 1.2, "azimuth": 195.0, "elevation": -40.0}


def last_sub_action(product: "object") -> str:
    """The sub-action of the step that finishes the product (its workflow's last)."""
    mdp = product.mdp
    last = [a for s, a, n in mdp.transitions if n == mdp.absorbing_state]
    return next(name for name in mdp.action_vector(int(last[0])) if name != WAIT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--product", default=None, metavar="NAME|DIR", help="the product (default: the shaker)")
    parser.add_argument("--before", default=None, metavar="SUB_ACTION",
                        help="build product 1 up to this sub-action (default: the workflow's last, so that "
                             "it stands assembled on its fixture)")
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=640)
    parser.add_argument("--out", required=True, metavar="PNG")
    args = parser.parse_args()
    product = load_product(args.product)
    before = args.before or last_sub_action(product)
    arms = next(tuple(agents) for name, agents in product.skills.robot_runs() if name == before) \
        if product.skills.sub_action(before).arms else (product.agents.setup_agent,)
    cell = CellSim(product.layout, product.agents)
    for step in human_setup(product.mdp, before, arms, product.agents.setup_agent):
        assignment = dict(step)
        execute_step(cell, product.skills, assignment, 1, {agent: SETUP_SECONDS_PER_SUB_ACTION for agent in assignment})
    for _ in range(round(SETTLE_SECONDS / cell.model.opt.timestep)):
        cell.step()
    # The human's hands are markers of a hand that is not modelled: left out of the picture.
    for geom in range(cell.model.ngeom):
        if cell.model.body_mocapid[cell.model.geom_bodyid[geom]] >= 0:
            cell.model.geom_rgba[geom, 3] = 0.0
    camera = mujoco.MjvCamera()
    camera.lookat[:], camera.distance = CAMERA["lookat"], CAMERA["distance"]
    camera.azimuth, camera.elevation = CAMERA["azimuth"], CAMERA["elevation"]
    # The offscreen framebuffer as large as the picture (the model's default is 640 x 480).
    cell.model.vis.global_.offwidth, cell.model.vis.global_.offheight = args.width, args.height
    with mujoco.Renderer(cell.model, args.height, args.width) as renderer:
        renderer.update_scene(cell.data, camera)
        image = renderer.render()
    with atomic_outputs([args.out], product.inputs) as (output,):
        output.write_bytes(_png(image))
    print(f"wrote {args.out}: product 1 of the {product.files.name} built up to {before}, {args.width}x{args.height}")


def _png(image: "object") -> bytes:
    import io

    buffer = io.BytesIO()
    plt.imsave(buffer, image, format="png")
    return buffer.getvalue()


if __name__ == "__main__":
    main()
