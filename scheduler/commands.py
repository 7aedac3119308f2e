"""`yumi-cell plan` and `yumi-cell train`: the optimal schedule by policy iteration, and seeded
learners (Q-learning, Delayed Q-learning, the model-based learner) on the twin's environment (thesis
chapter 5)."""

import argparse
import os
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from cell.commands import add_product_arguments, load_product_of
from scheduler.experiments import (ALGORITHMS, DEFAULT_EPISODES, ENVIRONMENTS, MAX_DELAYED_M, MAX_EPISODES,
                                   MAX_EPS1_S, MAX_JOBS, MAX_SEEDS, CellSetting, TrainingConfig,
                                   check_jobs, check_run_size, median_episodes, train_seeds)
from scheduler.metrics import WaitSplit, schedule_indexes
from scheduler.pipeline_command import add_pipeline_arguments
from scheduler.policy_iteration import GAMMA, reference_optimum
from scheduler.recording import write_learning_curves
from scheduler.scenarios import FULL_MDP_SCENARIO, THESIS_SCENARIOS, build_scenario
from scheduler.schedule import format_event_schedule, format_schedule, schedule_steps
from scheduler.strategies import STRATEGIES
from twin.atomic import validate_output
from twin.durations import RewardModel, duration_value, read_durations, reward_model
from twin.errors import YumiCellError
from twin.commands import add_workflow_arguments, compile_from_args
from twin.events import DEFAULT_MAX_SEARCH_STATES, EventTwin
from twin.json_output import json_text
from twin.mdp import AssemblyMDP
from twin.parallel import add_ray_argument
from twin.rrd import recording_parts


DISPATCHES = ("steps", "event")
# Observations a prior durations table counts as: a few, so that a handful of measurements in the
# cell outweigh a table that is wrong about them.
DEFAULT_PRIOR_WEIGHT = 3.0
# The search keeps about 1 kB per state (the shaker's: 0.6 MB at the peak for 710 states) and visits
# some 10,000 a second: ten million is some 10 GB and a quarter of an hour, five times the default.
MAX_SEARCH_STATES = 10_000_000


def load_model(args: argparse.Namespace) -> tuple[AssemblyMDP, RewardModel]:
    mdp = compile_from_args(args)
    return mdp, reward_model(mdp, read_durations(args.durations), args.human_var)


def _rate(value: float | None, decimals: int, unit: str = "") -> str:
    """An index that is undefined at a cycle time of 0 s (None) reads "undefined"."""
    return "undefined" if value is None else f"{value:.{decimals}f}{unit}"


def _plan(args: argparse.Namespace) -> int:
    if args.dispatch == "pipeline":
        from scheduler.pipeline_command import plan_pipeline

        return plan_pipeline(args)
    if args.products is not None:
        raise YumiCellError("--products: one product is planned at a time but with --dispatch pipeline")
    mdp, rewards = load_model(args)
    optimum = reference_optimum(mdp, rewards)
    if args.dispatch == "event":
        return _plan_events(args, mdp, rewards, optimum.cycle_time)
    indexes = schedule_indexes(WaitSplit.of(mdp), rewards.mean[optimum.path])
    if args.json:
        print(json_text({
            "dispatch": "steps", "workflow": mdp.source, "durations": args.durations, "gamma": GAMMA,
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
    print(f"throughput            {_rate(indexes.throughput_per_hour, 2, ' pz/h')} (WIP 1)")
    print(f"efficiency            human {_rate(indexes.human_efficiency, 4)}, "
          f"robot {_rate(indexes.robot_efficiency, 4)}")
    print(f"OEE                   with the human's wait {_rate(indexes.human_oee, 4)}, "
          f"with the robot's wait {_rate(indexes.robot_oee, 4)} (utilisation 0.95, quality 0.98)")
    return 0


def _plan_events(args: argparse.Namespace, mdp: AssemblyMDP, rewards: RewardModel,
                 synchronous: float) -> int:
    """The exact optimum when each sub-agent starts as soon as it is free (twin/events.py)."""
    schedule = EventTwin(mdp, rewards).optimal_schedule(args.max_search_states)
    waits = schedule.wait_times(mdp.sub_agents)
    if args.json:
        print(json_text({
            "dispatch": "event", "workflow": mdp.source, "durations": args.durations,
            "cycle_time": schedule.cycle_time, "synchronous_cycle_time": synchronous,
            "schedule": schedule.to_json(), "wait_times": waits, "states_searched": schedule.states_searched,
        }))
        return 0
    print(format_event_schedule(mdp.sub_agents, schedule))
    print()
    gain = 100 * (schedule.cycle_time / synchronous - 1) if synchronous > 0 else 0.0
    print(f"expected cycle time   {schedule.cycle_time:.4f} s event-driven (exact, "
          f"{schedule.states_searched:,} states searched); synchronous {synchronous:.4f} s ({gain:+.1f} %)")
    print("wait time             " + ", ".join(f"{agent} {seconds:.4f} s" for agent, seconds in waits.items()))
    return 0


def _train(args: argparse.Namespace) -> int:
    inputs = [args.workflow, args.durations, *([args.prior] if args.prior is not None else [])]
    if args.record_episodes and (args.env != "cell" or args.rrd is None):
        raise YumiCellError("--record-episodes: the 3-D of the episodes is the physics cell's: give --env cell "
                            "and --rrd FILE")
    if args.prior is not None and args.algorithm != "model-based":
        raise YumiCellError("--prior: only the model-based learner starts from a durations table")
    config = TrainingConfig(algorithm=args.algorithm,
                            episodes=(DEFAULT_EPISODES[args.algorithm] if args.episodes is None
                                      else args.episodes),
                            strategy=args.strategy, averaged_reward=args.averaged_reward,
                            m=args.m, eps1=args.eps1, env=args.env, dispatch=args.dispatch,
                            prior_weight=args.prior_weight if args.prior is not None else 0.0)
    if args.seeds < 1 or args.jobs < 1:
        raise YumiCellError("--seeds and --jobs must be at least 1")
    check_jobs(args.jobs)
    check_run_size(config.episodes, args.seeds)
    if args.rrd is not None:
        validate_output(args.rrd, inputs, "--rrd")  # before the training, not after it
    if args.env == "cell":
        product = load_product_of(args)
        mdp = product.mdp
        rewards = reward_model(mdp, read_durations(args.durations), args.human_var)
    else:
        mdp, rewards = load_model(args)
    prior = reward_model(mdp, read_durations(args.prior)) if args.prior is not None else None
    # A scenario only pins choices and keeps the optimal path, so its optimum is the full MDP's.
    optimum = reference_optimum(mdp, rewards)
    scenario = build_scenario(mdp, optimum, args.scenario)
    if args.dispatch == "event":
        if args.scenario != FULL_MDP_SCENARIO:
            raise YumiCellError("--scenario: the thesis' scenarios pin synchronous steps; --dispatch event learns "
                                "on the whole workflow")
        best = EventTwin(mdp, rewards).optimal_schedule().cycle_time
    else:
        best = optimum.cycle_time
    # A scrapped product costs the cell the time to build another: at best the optimal cycle time.
    cell = (CellSetting(product.layout, product.agents, product.skills, product.layout.max_products, best)
            if args.env == "cell" else None)
    with recording_parts(args.rrd) if args.record_episodes else nullcontext() as episodes:
        results = train_seeds(scenario.mdp, rewards, config, list(range(args.seeds)),
                              best, jobs=args.jobs, prior=prior, cell=cell, episodes=episodes)
        if args.rrd is not None:
            write_learning_curves(args.rrd, results, best, inputs, episodes)
    median = median_episodes(results)
    phases = [r.learning_phase_time for r in results if r.learning_phase_time is not None]
    if args.json:
        print(json_text({
            "workflow": mdp.source, "algorithm": config.algorithm, "episodes": config.episodes,
            "strategy": config.strategy if config.algorithm == "q-learning" else None,
            "averaged_reward": config.averaged_reward if config.algorithm == "q-learning" else None,
            "m": config.m if config.algorithm == "delayed-q" else None,
            "eps1": config.eps1 if config.algorithm == "delayed-q" else None,
            "human_var": args.human_var, "scenario": scenario.thesis_n,
            "free_pairs": scenario.free_pairs, "optimal_cycle_time": best, "dispatch": config.dispatch,
            "seeds": [r.seed for r in results],
            "episodes_to_optimal": [r.episodes_to_optimal for r in results],
            "median_episodes_to_optimal": median,
            "final_optimal": [r.final_optimal for r in results],
            "final_cycle_time": [r.final_cycle_time for r in results],
            "learning_phase_time": [r.learning_phase_time for r in results],
            "mean_learning_phase_time": float(np.mean(phases)) if phases else None,
            "env": config.env, "prior": None if args.prior is None else str(args.prior),
            "prior_weight": config.prior_weight if args.prior is not None else None,
            "wall_time": [r.wall_time for r in results],
            **({"cell_time": [r.cell_time for r in results], "failures": [r.failures for r in results],
                "cell_time_to_optimal": [r.cell_time_to_optimal for r in results],
                "wall_time_to_optimal": [r.wall_time_to_optimal for r in results]} if config.env == "cell" else {}),
        }))
        return 0
    print(f"scenario n = {scenario.thesis_n}: {scenario.free_pairs} free state-action pairs; "
          f"optimal expected cycle time {best:.4f} s ({config.dispatch} dispatch)")
    in_cell = config.env == "cell"
    print(f"{'seed':>4}  {'episodes to optimal':>19}  {'final optimal':>13}  "
          f"{'final cycle [s]':>15}  {'learning phase [s]':>18}"
          + (f"  {'cell time [s]':>13}  {'wall [s]':>8}  failures" if in_cell else ""))
    for r in results:
        converged = "never" if r.episodes_to_optimal is None else str(r.episodes_to_optimal)
        phase = "-" if r.learning_phase_time is None else f"{r.learning_phase_time:.1f}"
        print(f"{r.seed:>4}  {converged:>19}  {'yes' if r.final_optimal else 'no':>13}  "
              f"{r.final_cycle_time:>15.4f}  {phase:>18}"
              + (f"  {r.cell_time:>13.1f}  {r.wall_time:>8.1f}  "
                 + (", ".join(f"{k} x{n}" for k, n in r.failures.items()) or "none") if in_cell else ""))
    converged = sum(r.episodes_to_optimal is not None for r in results)
    print(f"median episodes to optimal  {'never' if median is None else f'{median:g}'} "
          f"({converged}/{len(results)} seeds converged)")
    if phases:
        print(f"mean learning phase         {np.mean(phases):.1f} s over the converged seeds")
    if args.rrd is not None:
        print(f"learning curves written to  {args.rrd}")
    return 0


def _variance(text: str) -> float:
    """argparse type of --human-var: the bounds of a variance in a durations file."""
    try:
        return duration_value(float(text), "var")
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _search_states(text: str) -> int:
    """argparse type of --max-search-states: a count from 1 to MAX_SEARCH_STATES."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of states, got {text!r}") from None
    if not 1 <= value <= MAX_SEARCH_STATES:
        raise argparse.ArgumentTypeError(f"must be 1 to {MAX_SEARCH_STATES:,} (about 1 kB of memory each), "
                                         f"got {value:,}")
    return value


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    add_workflow_arguments(parser)
    parser.add_argument("--durations", metavar="TOML",
                        help="sub-action durations (default: the product's calibrated.toml)")
    parser.add_argument("--human-var", type=_variance, metavar="V",
                        help="variance (s²) of every human sub-action (thesis: low 0.25, high 1.0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def add_dispatch_arguments(parser: argparse.ArgumentParser, dispatches: tuple[str, ...] = DISPATCHES) -> None:
    pipeline = ("; pipeline: several products at once, sharing the sub-agents and the fixtures"
                if "pipeline" in dispatches else "")
    parser.add_argument("--dispatch", choices=dispatches, default="steps",
                        help="steps: the thesis' synchronous steps (a step lasts as long as its slowest "
                             "sub-action; default); event: each sub-agent starts as soon as it is free" + pipeline)
    parser.add_argument("--max-search-states", type=_search_states, default=DEFAULT_MAX_SEARCH_STATES, metavar="N",
                        help=f"--dispatch event: refuse a search of more than N states, at most "
                             f"{MAX_SEARCH_STATES:,} (default {DEFAULT_MAX_SEARCH_STATES:,})")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the scheduler's sub-commands."""
    plan = subparsers.add_parser(
        "plan", help="optimal schedule by policy iteration at the expected durations",
        description="Policy iteration (thesis algorithm 13) at the expected durations: the optimal "
                    "schedule, its expected cycle time, wait times, throughput and OEE; with --dispatch "
                    "event, the exact optimum when every sub-agent starts as soon as it is free; with "
                    "--dispatch pipeline, the shortest schedule of --products N at once (OR-Tools CP-SAT), "
                    "the sub-agents and the fixtures each product holds shared among them.")
    add_model_arguments(plan)
    add_dispatch_arguments(plan, (*DISPATCHES, "pipeline"))
    add_pipeline_arguments(plan)
    add_product_arguments(plan, skills=True, product=False)
    plan.set_defaults(func=_plan)

    train = subparsers.add_parser(
        "train", help="seeded Q-learning, Delayed Q-learning or model-based runs on the twin",
        description="K seeded learners (thesis algorithms 1 and 2, or the model-based learner of the "
                    "sub-action durations) on the twin's environment: episodes to the optimal policy, final "
                    "schedule, learning-phase working time.")
    add_model_arguments(train)
    train.add_argument("--algorithm", required=True, choices=ALGORITHMS)
    train.add_argument("--strategy", default="B-C", choices=STRATEGIES,
                       help="Q-learning α-ε strategy of thesis §5.2.1.1 (default B-C)")
    train.add_argument("--averaged-reward", action="store_true",
                       help="Q-learning with the averaged reward (eq. 5.5-5.6)")
    train.add_argument("--m", type=int, default=1,
                       help=f"Delayed Q-learning m, 1 to {MAX_DELAYED_M:,} (default 1)")
    train.add_argument("--eps1", type=float, default=1.0,
                       help=f"Delayed Q-learning ε1, over 0 to {MAX_EPS1_S:g} s (default 1)")
    train.add_argument("--scenario", type=int, default=326, choices=THESIS_SCENARIOS,
                       help="free actions of thesis §5.2.2: 6, 55 or 326 (the full MDP, default)")
    train.add_argument("--episodes", type=int, metavar="N",
                       help=f"learning episodes per seed (default {DEFAULT_EPISODES['q-learning']} "
                            f"for Q-learning, {DEFAULT_EPISODES['delayed-q']} for Delayed Q, "
                            f"{DEFAULT_EPISODES['model-based']} for model-based; at most "
                            f"{MAX_EPISODES})")
    train.add_argument("--seeds", type=int, default=10, metavar="K",
                       help=f"seeds 0..K-1 (default 10, at most {MAX_SEEDS})")
    train.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="J",
                       help=f"parallel processes, at most one per seed and CPU, 1 to {MAX_JOBS} (default: "
                            "the CPU count)")
    train.add_argument("--dispatch", choices=DISPATCHES, default="steps",
                       help="steps: the thesis' synchronous steps (default); event: model-based, a product an "
                            "episode to the exact event-driven schedule of its estimates")
    train.add_argument("--env", choices=ENVIRONMENTS, default="twin",
                       help="where the learner learns: the twin (durations drawn from the table; default) or "
                            "the physics cell (each step's sub-actions executed there, one product an episode)")
    train.add_argument("--prior", type=Path, metavar="TOML",
                       help="model-based: start from this durations table (e.g. the calibrated one) as prior "
                            "observations")
    train.add_argument("--prior-weight", type=float, default=DEFAULT_PRIOR_WEIGHT, metavar="W",
                       help=f"--prior: how many observations of each sub-action it counts as (default "
                            f"{DEFAULT_PRIOR_WEIGHT:g})")
    add_product_arguments(train, skills=True, product=False)
    add_ray_argument(train)
    train.add_argument("--rrd", metavar="FILE", help="write the learning curves as a rerun recording")
    train.add_argument("--record-episodes", action="store_true",
                       help="--env cell: also record the cell's 3-D into --rrd, every episode of every seed one "
                            "after the other on sim_time, each in a slot of its own")
    train.set_defaults(func=_train)
