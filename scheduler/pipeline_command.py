"""`yumi-cell plan --products N --dispatch pipeline`: N products through the cell at once, sharing the
sub-agents and the fixtures the product's data says each product holds (`cell/resources.py`,
`scheduler/pipeline.py`), beside one product at a time."""

import argparse
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cell.commands import load_product_of
from cell.resources import ArmRules, FixtureHold, arm_rules, fixture_holds
from scheduler.pipeline import (DEFAULT_TIME_LIMIT, TAKT_RESOLUTION, HeldFixture, PipelineEntry, PipelineSchedule, assign_copies,
                                held_fixtures, periodic_schedule, pipeline_schedule)
from scheduler.schedule import table
from twin.durations import RewardModel, read_durations, reward_model
from twin.errors import YumiCellError
from twin.json_output import json_text

if TYPE_CHECKING:
    from cell.product import Product
    from twin.mdp import AssemblyMDP

# A search of more than an hour of CP-SAT's deterministic time is a study, not a plan.
MAX_TIME_LIMIT = 3600.0


def time_limit(text: str) -> float:
    """argparse type of --time-limit: over 0 to MAX_TIME_LIMIT deterministic seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= MAX_TIME_LIMIT):
        raise argparse.ArgumentTypeError(f"must be over 0 and at most {MAX_TIME_LIMIT:g} s, got {text}")
    return value


def add_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--products", type=int, default=None, metavar="N",
                        help="--dispatch pipeline: products through the cell at once, from 1 to as many as the "
                             "product's warehouses hold a cell for and the box a slot (default 1)")
    parser.add_argument("--time-limit", type=time_limit, default=DEFAULT_TIME_LIMIT, metavar="S",
                        help=f"--dispatch pipeline: stop the search after S of CP-SAT's deterministic time (a unit "
                             f"of its own, several seconds of wall time; the same result on any machine) and print "
                             f"the best schedule with its bound (default {DEFAULT_TIME_LIMIT:g})")
    parser.add_argument("--periodic", action="store_true",
                        help="--dispatch pipeline: also the steady state of a long run, a periodic schedule: one "
                             "product's sub-actions that every next product repeats a takt later (the search "
                             "takes --time-limit again, and wants more of it than the products at once)")


def _per_hour(products: int, makespan: float) -> float | None:
    return 3600.0 * products / makespan if makespan > 0 else None


@dataclass(frozen=True)
class PlannedPipeline:
    """The schedule of the products asked for, the fixtures they hold, how the arms' work is kept
    apart, and one product's schedule alone."""

    schedule: PipelineSchedule
    holds: tuple[FixtureHold, ...]
    # How the arms' work is kept apart.
    rules: ArmRules
    # How many copies of each fixture the cell has.
    copies: dict[str, int]
    # One product with the cell to itself, where it was planned (not for a schedule read from a file).
    alone: PipelineSchedule | None = None

    @property
    def copy_of(self) -> dict[tuple[int, str], int]:
        """The copy of each fixture each product holds (`assign_copies`)."""
        return assign_copies(self.schedule.holds, self.copies)

    @property
    def fixtures(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(h.fixture for h in self.holds))


def _means(rewards: RewardModel, mdp: "AssemblyMDP") -> dict[tuple[str, str], float]:
    """Each (sub-action, sub-agent)'s expected duration: what the search plans with."""
    return {key: mean for key, (mean, _) in rewards.per_sub_action(mdp).items()}


def plan_products(product: "Product", rewards: RewardModel, products: int, time_limit: float) -> PlannedPipeline:
    """`products` products at once (`scheduler/pipeline.py`), and one alone to compare with."""
    most = product.layout.max_products
    if not 1 <= products <= most:
        raise YumiCellError(f"--products: the {product.files.name}'s warehouses and the box hold {most} products "
                            f"(product k from cell k), got {products}")
    mdp = product.mdp
    means = _means(rewards, mdp)
    holds = fixture_holds(product.skills, product.layout, mdp.graph)
    rules = arm_rules(product.skills, product.layout, mdp.graph)
    schedule, alone = pipeline_schedule(mdp.graph, means, mdp.sub_agents, holds, products,
                                        product.layout.fixture_copies, time_limit, rules)
    return PlannedPipeline(schedule, holds, rules, product.layout.fixture_copies, alone)


def pipeline_table(planned: PlannedPipeline, agents: tuple[str, ...]) -> str:
    """The schedule as a Gantt table (`gantt_table`)."""
    return gantt_table(planned.schedule.entries, planned.schedule.holds, agents, planned.fixtures)


def gantt_table(entries: tuple[PipelineEntry, ...], holds: tuple[HeldFixture, ...], agents: tuple[str, ...],
                fixtures: tuple[str, ...]) -> str:
    """Each sub-agent's sub-actions in turn with their product, then each fixture's holds."""
    rows = [[agent, str(e.product), e.sub_action, f"{e.start:.3f}", f"{e.end:.3f}",
             " + ".join(a for a in e.agents if a != agent)]
            for agent in agents for e in sorted(entries, key=lambda e: e.start) if agent in e.agents]
    rows += [[h.fixture, str(h.product), "(held)", f"{h.start:.3f}", f"{h.end:.3f}", ""]
             for fixture in fixtures for h in sorted(holds, key=lambda h: h.start) if h.fixture == fixture]
    return table(["Sub-agent", "Product", "Sub-action", "Start [s]", "End [s]", "Together with"], rows,
                 numbers=(3, 4))


def _proof(optimal: bool, value: float, bound: float, time_limit: float) -> str:
    return ("optimal" if optimal else
            f"best found in {time_limit:g} s; bound {bound:.3f} s, gap {100 * (value - bound) / value:.1f} %")


def plan_pipeline(args: argparse.Namespace) -> int:
    product = load_product_of(args)
    products = 1 if args.products is None else args.products
    mdp = product.mdp
    rewards = reward_model(mdp, read_durations(args.durations), args.human_var)
    planned = plan_products(product, rewards, products, args.time_limit)
    means = _means(rewards, mdp)
    schedule, alone, fixtures = planned.schedule, planned.alone, planned.fixtures
    utilisation = schedule.utilisation(mdp.sub_agents, fixtures, planned.copies)
    alone_utilisation = alone.utilisation(mdp.sub_agents, fixtures, planned.copies)
    copied = {name: n for name, n in planned.copies.items() if n > 1}
    # What the copies buy: the same products with one of each fixture.
    single = (pipeline_schedule(mdp.graph, means, mdp.sub_agents, planned.holds, products, {},
                                args.time_limit, planned.rules)[0] if copied else None)
    periodic = (periodic_schedule(mdp.graph, means, mdp.sub_agents, planned.holds, planned.copies,
                                  planned.rules, alone, args.time_limit) if args.periodic else None)
    if args.json:
        print(json_text({
            "dispatch": "pipeline", "products": products, "workflow": mdp.source, "durations": args.durations,
            "makespan": schedule.makespan, "takt": schedule.takt(alone.makespan),
            "throughput_per_hour": _per_hour(products, schedule.makespan), "bound": schedule.bound,
            "optimal": schedule.optimal, "schedule": schedule.to_json(),
            "fixture_holds": [{"product": h.product, "fixture": h.fixture, "start": h.start, "end": h.end}
                              for h in schedule.holds],
            "utilisation": utilisation,
            "one_at_a_time": {"makespan": alone.makespan * products,
                              "throughput_per_hour": _per_hour(1, alone.makespan), "utilisation": alone_utilisation},
            **({"fixture_copies": copied, "one_copy_each": {
                "makespan": single.makespan, "throughput_per_hour": _per_hour(products, single.makespan),
                "optimal": single.optimal}} if single is not None else {}),
            **({"periodic": {
                "takt": periodic.takt, "throughput_per_hour": periodic.throughput_per_hour, "bound": periodic.bound,
                "optimal": periodic.optimal, "span": periodic.span,
                "schedule": [{"agent": agent, "sub_action": e.sub_action, "start": e.start, "end": e.end}
                             for e in sorted(periodic.entries, key=lambda e: e.start) for agent in e.agents]}}
               if periodic is not None else {}),
        }))
        return 0
    print(pipeline_table(planned, mdp.sub_agents))
    print()
    proof = _proof(schedule.optimal, schedule.makespan, schedule.bound, args.time_limit)
    print(f"makespan              {schedule.makespan:.3f} s for {products} product(s) ({proof}); one at a time "
          f"{alone.makespan * products:.3f} s")
    if single is not None:
        print(f"with one of each      {single.makespan:.3f} s ({_proof(single.optimal, single.makespan, single.bound, args.time_limit)}): "
              + ", ".join(f"{n} × {name}" for name, n in copied.items())
              + f" save {single.makespan - schedule.makespan:.3f} s")
    takt = ("" if products == 1 else
            f"; takt {schedule.takt(alone.makespan):.3f} s (what each product after the first adds)")
    print(f"per product           {schedule.makespan / products:.3f} s{takt}")
    print(f"throughput            {_per_hour(products, schedule.makespan):.2f} products/h (one at a time "
          f"{_per_hour(1, alone.makespan):.2f})")
    print("utilisation           " + ", ".join(f"{name} {utilisation[name]:.2f} ({alone_utilisation[name]:.2f})"
                                             for name in (*mdp.sub_agents, *fixtures))
          + "  (one at a time in brackets)")
    if periodic is not None:
        print(f"\nperiodic schedule (a long run's steady state: each product as this one, a takt after the one "
              f"before)\n")
        print(gantt_table(periodic.entries, held_fixtures(list(periodic.entries), planned.holds), mdp.sub_agents,
                          fixtures))
        proof = (f"the shortest to {TAKT_RESOLUTION:g} s" if periodic.optimal
                 else _proof(False, periodic.takt, periodic.bound, args.time_limit))
        print(f"\ntakt                  {periodic.takt:.3f} s ({proof}); each product spans "
              f"{periodic.span:.3f} s; throughput {periodic.throughput_per_hour:.2f} products/h")
    return 0
