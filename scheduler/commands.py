"""`yumi-cell plan` and `yumi-cell train`: the optimal schedule by policy iteration, and seeded
learners (Q-learning, Delayed Q-learning) on the twin's environment (thesis chapter 5)."""

import argparse
import json
from typing import Any

import numpy as np

from scheduler.metrics import WaitSplit, schedule_indexes
from scheduler.policy_iteration import GAMMA, reference_optimum
from scheduler.schedule import format_schedule, schedule_steps
from twin.durations import RewardModel, read_durations, reward_model
from twin.mdp import AssemblyMDP, compile_workflow


def _load(args: argparse.Namespace) -> tuple[AssemblyMDP, RewardModel]:
    mdp = compile_workflow(args.workflow)
    return mdp, reward_model(mdp, read_durations(args.durations), args.human_var)


def _plan(args: argparse.Namespace) -> int:
    mdp, rewards = _load(args)
    optimum = reference_optimum(mdp, rewards)
    indexes = schedule_indexes(WaitSplit.of(mdp), rewards.mean[optimum.path])
    if args.json:
        print(json.dumps({
            "workflow": mdp.source, "durations": args.durations, "gamma": GAMMA,
            "cycle_time": optimum.cycle_time,
            "schedule": schedule_steps(mdp, optimum.path),
            "policy_iteration_iterations": optimum.solution.iterations,
            **{name: value for name, value in vars(indexes).items() if name != "cycle_time"},
        }))
        return 0
    print(format_schedule(mdp, optimum.path, rewards))
    print()
    print(f"expected cycle time   {indexes.cycle_time:.4f} s  (policy iteration, gamma {GAMMA}, "
          f"{optimum.solution.iterations} iterations)")
    print(f"wait time             human {indexes.human_wait:.4f} s, robot {indexes.robot_wait:.4f} s")
    print(f"throughput            {indexes.throughput_per_hour:.2f} pz/h (WIP 1)")
    print(f"efficiency            human {indexes.human_efficiency:.4f}, "
          f"robot {indexes.robot_efficiency:.4f}")
    print(f"OEE                   with the human's wait {indexes.human_oee:.4f}, "
          f"with the robot's wait {indexes.robot_oee:.4f} (utilisation 0.95, quality 0.98)")
    return 0


def _add_model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("workflow", help="the .drawio workflow")
    parser.add_argument("--durations", required=True, metavar="TOML", help="sub-action durations")
    parser.add_argument("--human-var", type=float, metavar="V",
                        help="variance (s²) of every human sub-action (thesis: low 0.25, high 1.0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the scheduler's sub-commands."""
    plan = subparsers.add_parser(
        "plan", help="optimal schedule by policy iteration at the expected durations",
        description="Policy iteration (thesis algorithm 13) at the expected durations: the optimal "
                    "schedule, its expected cycle time, wait times, throughput and OEE.")
    _add_model_arguments(plan)
    plan.set_defaults(func=_plan)
