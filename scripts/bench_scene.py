"""Simulation speed of the full cell holding still at `home`: steps per second and real-time factor.

Run: PYTHONPATH=. python scripts/bench_scene.py [--sim-seconds 10] [--product NAME|DIR]
"""

import argparse
import time

import mujoco

from cell.layout import load_layout
from cell.scene import compile_scene
from twin.products import product_files

# Let the pieces settle before timing, so the timed steps are the steady resting state.
WARMUP_SECONDS = 0.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=10.0, help="simulated time to step (default 10)")
    parser.add_argument("--product", default=None, metavar="NAME|DIR", help="the product (default: the shaker)")
    args = parser.parse_args()

    model = compile_scene(load_layout(product_files(args.product).layout))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, nstep=round(WARMUP_SECONDS / model.opt.timestep))

    steps = round(args.sim_seconds / model.opt.timestep)
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=steps)
    elapsed = time.perf_counter() - start

    steps_per_second = steps / elapsed
    print(f"model: {model.nbody} bodies, {model.ngeom} geoms, nq={model.nq}, nv={model.nv}, "
          f"timestep {model.opt.timestep * 1e3:g} ms, {data.ncon} contacts at rest")
    print(f"{steps} steps in {elapsed:.3f} s: {steps_per_second:.0f} steps/s, "
          f"real-time factor {steps_per_second * model.opt.timestep:.2f}")


if __name__ == "__main__":
    main()
