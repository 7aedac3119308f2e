"""`yumi-cell play`: the optimal schedule (policy iteration, or one that `plan --json` wrote) played
product after product in the physics cell and recorded with rerun.

Planning and playing meet here, at the command level: the cell receives the schedule as plain data
(per step, sub-agent → sub-action, the planned duration and the human's drawn durations).
"""

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scheduler.commands import add_model_arguments, load_model
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import expected_cycle_time, format_schedule
from twin.atomic import atomic_outputs, validate_output
from twin.durations import RewardModel, human_agents
from twin.errors import YumiCellError
from twin.json_output import json_text
from twin.mdp import WAIT, AssemblyMDP

if TYPE_CHECKING:
    from cell.playback import PlannedStep

# Product k takes its pieces from warehouse cell k; the warehouses hold six (thesis §4.3), and a
# seventh product is refused rather than refilled: refilling is not a sub-action of the workflow.
MAX_PRODUCTS = 6
PLAYBACK_APPLICATION_ID = "yumi_cell_playback"


def register(subparsers: argparse._SubParsersAction) -> None:
    play = subparsers.add_parser(
        "play", help="play the optimal schedule in the physics cell, product after product, recorded with rerun",
        description="Plan the optimal schedule with policy iteration (or read one that `plan --json` wrote) and "
                    "execute it in the simulated cell: each step's sub-actions at once, the arms in physics, "
                    "the human kinematically with durations drawn from the table; every sub-action checked, "
                    "every product checked assembled and in the box; the whole run written to a rerun recording.")
    add_model_arguments(play)
    play.add_argument("--schedule", type=Path, metavar="FILE", help="the JSON that `plan --json` wrote")
    play.add_argument("--products", type=int, default=1, metavar="N",
                      help=f"products to assemble, 1 to {MAX_PRODUCTS} (product k from warehouse cells k; default 1)")
    play.add_argument("--seed", type=int, default=0, help="seed of the human's drawn durations")
    play.add_argument("--layout", type=Path, default=None, help="cell layout file (default: assets/cell/layout.toml)")
    play.add_argument("--skills", type=Path, default=None,
                      help="sub-actions as data (default: assets/skills/shaker.toml)")
    play.add_argument("--rrd", required=True, metavar="FILE", help="write the recording here")
    play.set_defaults(func=_play)


def read_schedule(path: Path, mdp: AssemblyMDP) -> list[int]:
    """The actions of a schedule file (`plan --json`'s object, or its `schedule` list alone), each
    step checked admissible where the steps before it lead."""
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise YumiCellError(f"{path}: cannot be read ({getattr(error, 'strerror', None) or error})") from None
    except json.JSONDecodeError as error:
        raise YumiCellError(f"{path}: not JSON ({error})") from None
    steps = raw.get("schedule") if isinstance(raw, dict) else raw
    if not isinstance(steps, list) or not steps:
        raise YumiCellError(f"{path}: expected a non-empty `schedule` list of steps, as `plan --json` writes")
    actions = {mdp.action_vector(a): a for a in range(mdp.n_actions)}
    path_actions, state = [], mdp.initial_state
    for number, step in enumerate(steps, start=1):
        element = f"{path}: schedule step {number}"
        if not isinstance(step, dict) or set(step) != set(mdp.sub_agents):
            raise YumiCellError(f"{element}: a step maps each sub-agent ({', '.join(mdp.sub_agents)}) to a "
                                f"sub-action or {WAIT}")
        vector = tuple(step[agent] for agent in mdp.sub_agents)
        action = actions.get(vector)
        if action is None or action not in mdp.admissible_actions(state):
            raise YumiCellError(f"{element}: {', '.join(f'{a} {s}' for a, s in step.items())} is not an action "
                                f"the workflow {mdp.source} admits after the steps before it")
        path_actions.append(int(action))
        state = int(mdp.successor[state, action])
    if state != mdp.absorbing_state:
        raise YumiCellError(f"{path}: the schedule ends before the product is assembled "
                            f"({len(steps)} steps lead to WIP {mdp.state_labels[state]})")
    return path_actions


def planned_steps(mdp: AssemblyMDP, rewards: RewardModel, path: list[int], products: int,
                  seed: int) -> list["PlannedStep"]:
    """The schedule as the cell plays it: per step, who does what, the expected duration, and the
    human's durations drawn from the table for each product (one stream per seed)."""
    from cell.playback import PlannedStep

    rng = np.random.default_rng(seed)
    humans = sorted(human_agents(mdp))
    draws = {product: [rewards.sample_durations(action, rng) for action in path]
             for product in range(1, products + 1)}
    steps = []
    for index, action in enumerate(path):
        vector = mdp.action_vector(action)
        assignment = {agent: name for agent, name in zip(mdp.sub_agents, vector) if name != WAIT}
        human_seconds = {product: {agent: float(draws[product][index][mdp.sub_agents.index(agent)])
                                   for agent in humans if agent in assignment} for product in draws}
        steps.append(PlannedStep(assignment, float(rewards.expected_duration[action]), human_seconds))
    return steps


def _play(args: argparse.Namespace) -> int:
    """Exit 0 when every product was completed and is in the box, 1 otherwise."""
    if not 1 <= args.products <= MAX_PRODUCTS:
        raise YumiCellError(f"--products: the warehouses hold {MAX_PRODUCTS} products (product k from cell k, "
                            f"thesis §4.3), got {args.products}")
    mdp, rewards = load_model(args)
    path = read_schedule(args.schedule, mdp) if args.schedule is not None else reference_optimum(mdp, rewards).path
    inputs = [p for p in (args.workflow, args.durations, args.schedule, args.layout, args.skills) if p is not None]
    validate_output(args.rrd, inputs, "--rrd")
    steps = planned_steps(mdp, rewards, path, args.products, args.seed)
    planned_cycle = expected_cycle_time(path, rewards)
    if not args.json:
        print(format_schedule(mdp, path, rewards))
        print(f"\nplanned cycle time {planned_cycle:.2f} s; playing {args.products} product(s) in the cell")

    from cell.layout import DEFAULT_LAYOUT, load_layout
    from cell.playback import play
    from cell.recorder import PoseRecorder
    from cell.simulation import CellSim
    from cell.subactions import DEFAULT_SKILLS, load_skills
    from twin.rrd import write_recording

    book = load_skills(args.skills or DEFAULT_SKILLS)
    cell = CellSim(load_layout(args.layout or DEFAULT_LAYOUT))
    started = time.perf_counter()
    with atomic_outputs([args.rrd], inputs) as (output,):
        played = write_recording(output, PLAYBACK_APPLICATION_ID, lambda recording: play(
            cell, book, steps, list(range(1, args.products + 1)), list(mdp.sub_agents),
            PoseRecorder(cell.model, cell.data, recording)))
    wall_time = time.perf_counter() - started
    records = [{"product": p.product, "step": index, "agent": e.agent, "sub_action": e.sub_action,
                "start": e.start, "end": e.end, "ok": e.ok, "cause": e.cause, "detail": e.detail}
               for p in played for index, step in enumerate(p.steps, start=1) for e in step]
    if args.json:
        print(json_text({
            "products": args.products, "completed": sum(p.complete for p in played),
            "in_box": sum(p.in_box for p in played), "cycle_times": [p.cycle_time for p in played],
            "planned_cycle_time": planned_cycle, "sim_time": float(cell.data.time), "wall_time": wall_time,
            "steps": records,
            "problems": [{"product": p.product, "problems": p.problems} for p in played if p.problems],
        }))
    else:
        print(f"\n{'product':<9}{'cycle s':>9}{'planned s':>11}  " + "".join(f"{a + ' wait s':>15}" for a in mdp.sub_agents)
              + "  result")
        for p in played:
            waits = p.wait_times(list(mdp.sub_agents))
            print(f"{p.product:<9}{p.cycle_time:>9.2f}{planned_cycle:>11.2f}  "
                  + "".join(f"{waits[a]:>15.2f}" for a in mdp.sub_agents) + f"  {p.verdict}")
        for record in records:
            if not record["ok"]:
                print(f"    product {record['product']} step {record['step']} {record['agent']} "
                      f"{record['sub_action']}: {record['cause']}: {record['detail']}")
        print(f"simulated {cell.data.time:.1f} s in {wall_time:.1f} s wall "
              f"({cell.data.time / wall_time:.1f}x real time)")
        print(f"recording written to {args.rrd}: open it with `rerun {args.rrd}`")
    return 0 if all(p.ok for p in played) else 1
