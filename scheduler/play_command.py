"""`yumi-cell play`: the optimal schedule (policy iteration, the event-driven search, or one that
`plan --json` wrote) played product after product in the physics cell and recorded with rerun.

Planning and playing meet here, at the command level: the cell receives the schedule as plain data
(per sub-action, who does it, what it waits for, where the plan puts it and the human's drawn
durations).
"""

import argparse
import json
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cell.commands import add_product_arguments, load_product_of, real_time
from cell.resources import FixtureHold, arm_rules, fixture_holds
from scheduler.commands import DISPATCHES, add_dispatch_arguments, add_model_arguments
from scheduler.pipeline import DEFAULT_TIME_LIMIT, SCALE, PipelineEntry, PipelineSchedule, conflict, held_fixtures
from scheduler.pipeline_command import PlannedPipeline, pipeline_table, plan_products, time_limit
from scheduler.policy_iteration import reference_optimum
from scheduler.schedule import expected_cycle_time, format_event_schedule, format_schedule
from twin.atomic import atomic_folder, atomic_outputs, validate_output_folder, validate_outputs
from twin.commands import add_seed_argument
from twin.durations import (MAX_MEAN_S, RewardModel, human_agents, read_durations, reward_model,
                            truncated_normal)
from twin.errors import InputFileError, YumiCellError
from twin.events import EventSchedule, EventTwin
from twin.inputs import read_input_text
from twin.json_output import json_text
from twin.mdp import WAIT, AssemblyMDP

if TYPE_CHECKING:
    import rerun as rr

    from cell.playback import PlannedJob, PlayedProduct
    from cell.simulation import CellSim
    from twin.atomic import PendingOutput

PLAYBACK_APPLICATION_ID = "yumi_cell_playback"


def register(subparsers: argparse._SubParsersAction) -> None:
    play = subparsers.add_parser(
        "play", help="play the optimal schedule in the physics cell, product after product, recorded with rerun",
        description="Plan the optimal schedule with policy iteration, or the event-driven one with --dispatch event "
                    "(or read one that `plan --json` wrote), or several products at once with --dispatch pipeline "
                    "(OR-Tools CP-SAT), and execute it in the simulated cell: each sub-action "
                    "as soon as what it waits for has ended (a synchronous step: the whole step before), the arms in physics, "
                    "the human kinematically with durations drawn from the table; every sub-action checked, "
                    "every product checked assembled and in the box; the whole run written to a rerun recording.")
    add_model_arguments(play)
    add_dispatch_arguments(play, (*DISPATCHES, "pipeline"))
    play.add_argument("--time-limit", type=time_limit, default=DEFAULT_TIME_LIMIT, metavar="S",
                      help="--dispatch pipeline: the planning search's limit, as `plan`'s")
    play.add_argument("--schedule", type=Path, metavar="FILE", help="the JSON that `plan --json` wrote")
    play.add_argument("--products", type=int, default=None, metavar="N",
                      help="products to assemble, from 1 to as many as the product's warehouses hold a cell for "
                           "and the box a slot (product k from warehouse cells k; default 1, or the pipelined "
                           "--schedule's count)")
    add_seed_argument(play, "the human's drawn durations")
    add_product_arguments(play, skills=True, product=False)
    play.add_argument("--rrd", required=True, metavar="FILE", help="write the recording here")
    play.add_argument("--video", metavar="FILE.mp4", default=None,
                      help="also write a video of the run (H.264 MP4, 640x480, the cell from the human's side, "
                           "each sub-agent's sub-action written on it; about 0.15 s of wall time a frame on a "
                           "software renderer)")
    play.add_argument("--pictures", metavar="DIR", default=None,
                      help="also write a picture of the cell (PNG, the video's view) as each sub-action ends, into "
                           "this folder (new or empty)")
    play.add_argument("--video-fps", type=_video_rate("--video-fps", MAX_VIDEO_FPS), default=DEFAULT_VIDEO_FPS,
                      metavar="F", help=f"the video's frames per second (default {DEFAULT_VIDEO_FPS:g})")
    play.add_argument("--video-speed", type=_video_rate("--video-speed", MAX_VIDEO_SPEED),
                      default=DEFAULT_VIDEO_SPEED, metavar="X",
                      help=f"simulated seconds per second of video (default {DEFAULT_VIDEO_SPEED:g}: real time)")
    play.set_defaults(func=_play)


DEFAULT_VIDEO_FPS, MAX_VIDEO_FPS = 10.0, 60.0
DEFAULT_VIDEO_SPEED, MAX_VIDEO_SPEED = 1.0, 100.0


def _video_rate(option: str, most: float) -> "Callable[[str], float]":
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {text!r}") from None
        if not 0.0 < value <= most:
            raise argparse.ArgumentTypeError(f"{option} must be above 0 and at most {most:g}, got {text}")
        return value
    return parse


@contextmanager
def filmed(cell: "CellSim", videos: list["PendingOutput"], fps: float, speed: float,
           pictures: Path | None, expected_time: float) -> Iterator[dict]:
    """While in the block, a video of `cell` is made into the one output of `videos` (none without
    one), checked frame by frame once the block ends, and a picture as each sub-action ends into
    the folder `pictures` (a progress line for the video, against the `expected_time` of the run);
    the dict yielded gets their counts and wall time."""
    film: dict = {}
    if not videos and pictures is None:
        yield film
        return
    from cell.video import DEFAULT_SIZE, SubActionPictures, VideoRecorder, check_video

    if videos:
        with videos[0].naming_errors():
            cell.cameras.append(VideoRecorder(cell.model, videos[0].tmp, fps, speed, expected_time=expected_time))
    if pictures is not None:
        cell.cameras.append(SubActionPictures(cell.model, cell.data, pictures))
    try:
        yield film
    finally:
        counts = [camera.close() for camera in cell.cameras]
        film["wall_time"] = sum(camera.wall_time for camera in cell.cameras)
        cell.cameras = []
    if videos:
        film["frames"] = counts[0]
        check_video(videos[0].tmp, videos[0].name, counts[0], DEFAULT_SIZE)
    if pictures is not None:
        film["pictures"] = counts[-1]


# A `plan --json` schedule is about 90 bytes per entry (the shaker's event-driven one: 13 entries,
# 1.4 kB): 4 MiB holds some 45,000 entries, far more sub-actions than a cell's workflow has, and is
# parsed in well under a second.
MAX_SCHEDULE_BYTES = 4 * 2**20
SCHEDULE_KEYS = {"agent", "sub_action", "start", "end"}


def _refuse_constant(constant: str) -> float:
    raise ValueError(f"{constant} is not a number JSON has (RFC 8259)")


def _read_json(path: Path) -> object:
    text = read_input_text(path, lambda message: InputFileError(path, message), MAX_SCHEDULE_BYTES, "schedule file")
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise InputFileError(path, "nested too deeply to be a schedule (as `plan --json` writes it)") from None
    except ValueError as error:  # JSONDecodeError, NaN or Infinity, an integer of over 4300 digits
        raise InputFileError(path, f"not JSON ({error})") from None


def _schedule_list(raw: object, path: Path, dispatch: str) -> list:
    """The `schedule` list of a `plan --json` object (or the list alone), of the dispatch asked for."""
    if isinstance(raw, dict) and raw.get("dispatch", "steps") != dispatch:
        given = raw["dispatch"]
        raise YumiCellError(f"{path}: a schedule of --dispatch {given if given in DISPATCHES else _shown(given)}, "
                            f"played with --dispatch {dispatch}; pass the same --dispatch as the plan")
    steps = raw.get("schedule") if isinstance(raw, dict) else raw
    if not isinstance(steps, list) or not steps:
        raise YumiCellError(f"{path}: expected a non-empty `schedule` list, as `plan --json` writes")
    return steps


def _shown(value: object) -> str:
    """A value from the file in a message, cut short: the line stays one line of sensible length."""
    text = json.dumps(value) if isinstance(value, str) else repr(value)
    return text if len(text) <= 40 else f"{text[:30]}... ({len(text)} characters)"


def read_schedule(path: Path, mdp: AssemblyMDP) -> list[int]:
    """The actions of a synchronous schedule file, each step checked admissible where the steps
    before it lead."""
    steps = _schedule_list(_read_json(path), path, "steps")
    actions = {mdp.action_vector(a): a for a in range(mdp.n_actions)}
    path_actions, state = [], mdp.initial_state
    for number, step in enumerate(steps, start=1):
        element = f"schedule step {number}"
        if (not isinstance(step, dict) or set(step) != set(mdp.sub_agents)
                or not all(isinstance(name, str) for name in step.values())):
            raise InputFileError(path, f"a step maps each sub-agent ({', '.join(mdp.sub_agents)}) to the name "
                                       f"of a sub-action or {WAIT}", element)
        vector = tuple(step[agent] for agent in mdp.sub_agents)
        action = actions.get(vector)
        if action is None or action not in mdp.admissible_actions(state):
            raise InputFileError(path, f"{', '.join(f'{a} {_shown(s)}' for a, s in step.items())} is not an "
                                       f"action the workflow {mdp.source} admits after the steps before it", element)
        path_actions.append(int(action))
        state = int(mdp.successor[state, action])
    if state != mdp.absorbing_state:
        raise YumiCellError(f"{path}: the schedule ends before the product is assembled "
                            f"({len(steps)} steps lead to WIP {mdp.state_labels[state]})")
    return path_actions


def _seconds(entry: dict, key: str, bound: float, path: Path, element: str) -> float:
    """An entry's `start` or `end`: a finite number of seconds from 0 to `bound`."""
    value = entry[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputFileError(path, f"'{key}' must be a number of seconds, got {_shown(value)}", element)
    # Compared before any conversion to float: an integer of 400 digits has no float.
    if not (isinstance(value, int) or math.isfinite(value)) or not 0 <= value <= bound:
        raise InputFileError(path, f"'{key}' must be from 0 to {bound:g} s (the file's entries, each at most "
                                   f"{MAX_MEAN_S:g} s long, one after another), got {_shown(value)}", element)
    return float(value)


def read_event_schedule(path: Path, twin: EventTwin) -> EventSchedule:
    """An event-driven schedule file (`plan --dispatch event --json`): its entries (one per sub-agent;
    a bimanual sub-action's arms at the same start) checked against the workflow by the twin."""
    entries = _schedule_list(_read_json(path), path, "event")
    # Every start of a plan is a sum of durations of the entries before it, each bounded by the durations table.
    bound = len(entries) * MAX_MEAN_S
    together: dict[tuple[str, float], list[str]] = {}
    first: dict[tuple[str, float], int] = {}  # (sub-action, start) → its first entry's number
    seen: dict[tuple[str, str, float], int] = {}  # (agent, sub-action, start) → its entry's number
    for number, entry in enumerate(entries, start=1):
        element = f"entry {number}"
        if (not isinstance(entry, dict) or not set(entry) <= SCHEDULE_KEYS
                or not {"agent", "sub_action", "start"} <= set(entry)):
            raise InputFileError(path, 'expected {"agent", "sub_action", "start", "end"} ("end" optional), '
                                       "as `plan --dispatch event --json` writes", element)
        for key in ("agent", "sub_action"):
            if not isinstance(entry[key], str):
                raise InputFileError(path, f"'{key}' must be a name, got {_shown(entry[key])}", element)
        start = _seconds(entry, "start", bound, path, element)
        if "end" in entry and _seconds(entry, "end", bound, path, element) < start:
            raise InputFileError(path, f"'end' {entry['end']:g} s is before its start {start:g} s", element)
        key = (entry["agent"], entry["sub_action"], start)
        if key in seen:
            raise InputFileError(path, f"repeats entry {seen[key]} ({entry['agent']} "
                                       f"{_shown(entry['sub_action'])} at {start:g} s)", element)
        seen[key] = number
        first.setdefault((entry["sub_action"], start), number)
        together.setdefault((entry["sub_action"], start), []).append(entry["agent"])
    return twin.replay([(name, tuple(agents), start, f"entry {first[name, start]}")
                        for (name, start), agents in together.items()], str(path))


def read_pipeline_schedule(path: Path, twin: EventTwin, product: "Product") -> PlannedPipeline:
    """A schedule of several products at once (`plan --dispatch pipeline --json`): each product's
    entries checked against the workflow as an event-driven schedule is, and all of them against
    what the products share (the sub-agents, the fixtures, the space between the arms)."""
    raw = _read_json(path)
    entries = _schedule_list(raw, path, "pipeline")
    bound = len(entries) * MAX_MEAN_S
    most = product.layout.max_products
    together: dict[tuple[int, str, float], list[str]] = {}
    first: dict[tuple[int, str, float], int] = {}
    ends: dict[tuple[int, str, float], float] = {}
    for number, entry in enumerate(entries, start=1):
        element = f"entry {number}"
        if not isinstance(entry, dict) or set(entry) != {"product", *SCHEDULE_KEYS}:
            raise InputFileError(path, 'expected {"product", "agent", "sub_action", "start", "end"}, as `plan '
                                       '--dispatch pipeline --json` writes', element)
        number_of = entry["product"]
        if isinstance(number_of, bool) or not isinstance(number_of, int) or not 1 <= number_of <= most:
            raise InputFileError(path, f"'product' must be a product's number from 1 to {most} (the "
                                       f"{product.files.name}'s warehouse cells), got {_shown(number_of)}", element)
        for key in ("agent", "sub_action"):
            if not isinstance(entry[key], str):
                raise InputFileError(path, f"'{key}' must be a name, got {_shown(entry[key])}", element)
        start, end = (_seconds(entry, key, bound, path, element) for key in ("start", "end"))
        if end < start:
            raise InputFileError(path, f"'end' {end:g} s is before its start {start:g} s", element)
        key = (number_of, entry["sub_action"], start)
        if entry["agent"] in together.get(key, []):
            raise InputFileError(path, f"repeats entry {first[key]}", element)
        first.setdefault(key, number)
        together.setdefault(key, []).append(entry["agent"])
        ends[key] = max(ends.get(key, end), end)
    products = sorted({k[0] for k in together})
    if products != list(range(1, len(products) + 1)):
        raise YumiCellError(f"{path}: the products must be numbered 1 to N, got {', '.join(map(str, products))}")
    if isinstance(raw, dict) and raw.get("products", len(products)) != len(products):
        raise YumiCellError(f"{path}: says {_shown(raw['products'])} products but has entries of {len(products)}")
    scheduled = []
    for number_of in products:
        own = [(name, tuple(agents), start, f"entry {first[k, name, start]} (product {k})")
               for (k, name, start), agents in together.items() if k == number_of]
        # The search's durations are whole milliseconds: each start may be half of one per entry early.
        options = twin.replayed_options(own, str(path), len(own) * 0.5 / SCALE)
        for option, (name, agents, start, _) in zip(options, sorted(own, key=lambda e: e[2])):
            scheduled.append(PipelineEntry(number_of, option.group, name, start, ends[number_of, name, start],
                                           option.panel.id, option.position))
    holds = fixture_holds(product.skills, product.layout, twin.graph)
    rules = arm_rules(product.skills, product.layout, twin.graph)
    schedule = PipelineSchedule(len(products), tuple(scheduled), held_fixtures(scheduled, holds),
                                max(e.end for e in scheduled), None, False)
    problem = conflict(schedule, holds, rules, product.layout.fixture_copies)
    if problem is not None:
        raise YumiCellError(f"{path}: {problem}")
    return PlannedPipeline(schedule, holds, rules, product.layout.fixture_copies)


def human_draws(mdp: AssemblyMDP, rewards: RewardModel, sub_actions: list[tuple[str, tuple[str, ...]]],
                products: int, seed: int) -> list[dict[int, float]]:
    """For each listed (sub-action, sub-agents) that a human executes, the human's duration in each
    product (1..`products`), drawn from the table by a generator of its own keyed by (seed,
    product, sub-action, occurrence): any schedule doing that sub-action in that product draws the
    same duration, so that schedules are compared on common random numbers."""
    spread = rewards.per_sub_action(mdp)
    humans = human_agents(mdp)
    number = {name: k for k, name in enumerate(mdp.sub_actions)}
    seen: dict[str, int] = {}
    draws = []
    for name, agents in sub_actions:
        occurrence = seen[name] = seen.get(name, -1) + 1
        human = next((agent for agent in agents if agent in humans), None)
        if human is None:
            draws.append({})
            continue
        mean, std = (np.array([value]) for value in spread[(name, human)])
        draws.append({product: float(truncated_normal(mean, std, np.random.default_rng(
            [seed, product, number[name], occurrence]))[0]) for product in range(1, products + 1)})
    return draws


def planned_steps(mdp: AssemblyMDP, rewards: RewardModel, path: list[int], products: int,
                  seed: int) -> list["PlannedJob"]:
    """A synchronous schedule as the cell plays it: each step's sub-actions waiting for the step
    before, at the expected durations, with the human's drawn durations (`human_draws`)."""
    from cell.playback import PlannedStep, jobs_of_steps

    steps = [PlannedStep({agent: name for agent, name in zip(mdp.sub_agents, mdp.action_vector(action))
                          if name != WAIT}, float(rewards.expected_duration[action])) for action in path]
    jobs = jobs_of_steps(steps)
    draws = human_draws(mdp, rewards, [(job.sub_action, job.agents) for job in jobs], products, seed)
    return [replace(job, human_seconds=seconds) for job, seconds in zip(jobs, draws)]


def planned_pipeline(mdp: AssemblyMDP, rewards: RewardModel, planned: PlannedPipeline,
                     seed: int) -> list["PlannedJob"]:
    """A schedule of several products at once as the cell plays it: each sub-action waiting for
    those of its product that complete its inputs, for its sub-agents' previous ones (of whichever
    product), and, where it takes a fixture, for the previous product's sub-action that frees it
    (to have started, or ended where the fixture is freed at the end); the human's durations drawn
    per product as `human_draws` draws them."""
    from cell.playback import PlannedJob

    entries = sorted(planned.schedule.entries, key=lambda e: (e.start, e.product))
    graph = mdp.graph
    index_of = {(e.product, e.gstate): k for k, e in enumerate(entries)}
    of_product: dict[int, list[int]] = {}
    for k, entry in enumerate(entries):
        of_product.setdefault(entry.product, []).append(k)
    draws: dict[int, float] = {}
    for number, own in of_product.items():
        for k, seconds in zip(own, human_draws(mdp, rewards, [(entries[k].sub_action, entries[k].agents) for k in own],
                                               number, seed)):
            if number in seconds:
                draws[k] = seconds[number]
    after: list[set[int]] = [set() for _ in entries]
    after_start: list[set[int]] = [set() for _ in entries]
    last_of: dict[str, int] = {}
    for k, entry in enumerate(entries):
        node = graph.gstates[entry.gstate]
        after[k] |= {index_of[entry.product, n] for n in node.panel_inputs[entry.panel]
                     if not graph.gstates[n].is_object}
        after[k] |= {last_of[a] for a in entry.agents if a in last_of}
        last_of.update({a: k for a in entry.agents})
    def wait_for_free(hold: FixtureHold, holder: int, waiting: int) -> None:
        """Job `waiting` waits for product `holder` to free the fixture."""
        own = of_product[holder]
        if hold.freed_by is None:  # held to the product's end: its last sub-action
            after[waiting].add(max(own, key=lambda k: entries[k].end))
        else:
            freer = next(k for k in own if entries[k].sub_action == hold.freed_by)
            (after if hold.freed_at_end else after_start)[waiting].add(freer)

    copy_of = planned.copy_of
    held = {(h.product, h.fixture): h for h in planned.schedule.holds}
    for hold in planned.holds:
        # The products in the order they take the fixture (entries are sorted by start): each waits
        # for the one before it on the same copy.
        takers = [k for k, e in enumerate(entries) if e.sub_action == hold.taken_by]
        for copy in set(copy_of[entries[k].product, hold.fixture] for k in takers):
            on_copy = [k for k in takers if copy_of[entries[k].product, hold.fixture] == copy]
            for previous, taker in zip(on_copy, on_copy[1:]):
                wait_for_free(hold, entries[previous].product, taker)
        # Work at the fixture outside its own hold: before another product's hold, or after it.
        for work in (k for k, e in enumerate(entries) if e.sub_action in hold.worked_by):
            for taker in takers:
                holder = entries[taker].product
                if holder == entries[work].product:
                    continue
                if entries[work].end <= held[holder, hold.fixture].start + 1e-9:
                    after[taker].add(work)
                else:
                    wait_for_free(hold, holder, work)
    # Between the arms, one at a time in the planned order.
    in_zone = [k for k, e in enumerate(entries) if any((e.sub_action, a) in planned.rules.zone for a in e.agents)]
    for previous, k in zip(in_zone, in_zone[1:]):
        after[k].add(previous)
    # A loose piece set after a robot's move of what it rests on, as planned.
    for loose, mover in planned.rules.loose_after:
        for k, e in enumerate(entries):
            moved = next((j for j in of_product[e.product] if entries[j].sub_action == mover), None)
            if e.sub_action == loose and moved is not None and entries[moved].end <= e.start + 1e-6:
                after[k].add(moved)
    return [PlannedJob(e.sub_action, e.agents, tuple(sorted(after[k])), e.start, e.end,
                       f"sub-action {k + 1}", {e.product: draws[k]} if k in draws else {}, e.product,
                       tuple(sorted(after_start[k])))
            for k, e in enumerate(entries)]


def planned_events(mdp: AssemblyMDP, rewards: RewardModel, schedule: EventSchedule, products: int,
                   seed: int) -> list["PlannedJob"]:
    """An event-driven schedule as the cell plays it: each sub-action waiting for those that complete
    its inputs and for its sub-agents' previous ones, with the human's drawn durations."""
    from cell.playback import PlannedJob

    draws = human_draws(mdp, rewards, [(e.sub_action, e.agents) for e in schedule.entries], products, seed)
    return [PlannedJob(e.sub_action, e.agents, e.after, e.start, e.end, f"sub-action {index + 1}", seconds)
            for index, (e, seconds) in enumerate(zip(schedule.entries, draws))]


def _play(args: argparse.Namespace) -> int:
    """Exit 0 when every product was completed and is in the box, 1 otherwise."""
    # Every file of the product read and checked before planning, and planning before any physics.
    product = load_product_of(args)
    most = product.layout.max_products
    products = 1 if args.products is None else args.products
    if not 1 <= products <= most:
        raise YumiCellError(f"--products: the {product.files.name}'s warehouses and the box hold {most} products "
                            f"(product k from cell k; refilling is not a sub-action of the workflow), got "
                            f"{products}")
    mdp = product.mdp
    rewards = reward_model(mdp, read_durations(args.durations), args.human_var)
    inputs = [*product.inputs, Path(args.durations), *([args.schedule] if args.schedule is not None else [])]
    if args.dispatch == "pipeline":
        if args.schedule is not None:
            planned = read_pipeline_schedule(args.schedule, EventTwin(mdp, rewards), product)
            if args.products not in (None, planned.schedule.products):
                raise YumiCellError(f"--products {args.products}: the schedule {args.schedule} is of "
                                    f"{planned.schedule.products} products")
        else:
            planned = plan_products(product, rewards, products, args.time_limit)
        products = planned.schedule.products
        jobs = planned_pipeline(mdp, rewards, planned, args.seed)
        planned_cycle, table = planned.schedule.makespan, pipeline_table(planned, mdp.sub_agents)
    elif args.dispatch == "event":
        twin = EventTwin(mdp, rewards)
        schedule = (read_event_schedule(args.schedule, twin) if args.schedule is not None
                    else twin.optimal_schedule(args.max_search_states))
        jobs = planned_events(mdp, rewards, schedule, products, args.seed)
        planned_cycle, table = schedule.cycle_time, format_event_schedule(mdp.sub_agents, schedule)
    else:
        path = read_schedule(args.schedule, mdp) if args.schedule is not None else reference_optimum(mdp, rewards).path
        jobs = planned_steps(mdp, rewards, path, products, args.seed)
        planned_cycle, table = expected_cycle_time(path, rewards), format_schedule(mdp, path, rewards)
    if args.video is not None and Path(args.video).suffix.lower() != ".mp4":
        raise YumiCellError(f"--video {args.video}: the video is MP4; give a file ending in .mp4")
    validate_outputs({"--rrd": args.rrd, "--video": args.video}, inputs)
    if args.pictures is not None:
        validate_output_folder(args.pictures, "--pictures")
    if not args.json:
        print(table)
        print(f"\nplanned cycle time {planned_cycle:.2f} s ({args.dispatch} dispatch); "
              f"playing {products} product(s) in the cell")

    from cell.blueprints import playback_blueprint
    from cell.gantt import executed_bars, log_gantt, planned_bars
    from cell.playback import play, play_together, style_product_series
    from cell.simulation import CellSim
    from twin.rrd import write_recording

    book = product.skills
    cell = CellSim(product.layout, product.agents)
    if args.dispatch == "pipeline":
        cell.fixture_copy = planned.copy_of
    agents = list(mdp.sub_agents)

    def planned_of(number: int) -> list["PlannedJob"]:
        """A product's planned jobs, as its played jobs hold their executions."""
        return [job for job in jobs if job.product == number] if args.dispatch == "pipeline" else jobs

    def planned_cycle_of(number: int) -> float:
        own = planned_of(number)
        return max(job.planned_end for job in own) - min(job.planned_start for job in own)

    def played_records(played: list["PlayedProduct"]) -> list[dict]:
        return [{"product": p.product, "label": job.label, "agent": e.agent, "sub_action": e.sub_action,
                 "start": e.start, "end": e.end, "planned_start": job.planned_start, "planned_end": job.planned_end,
                 "ok": e.ok, "cause": e.cause, "detail": e.detail}
                for p in played for job, executions in zip(planned_of(p.product), p.jobs) for e in executions]

    def record(recording: "rr.RecordingStream") -> tuple[list["PlayedProduct"], list[dict]]:
        """The run, then its Gantt chart and the layout the recording opens on."""
        played = (play_together(cell, book, jobs, agents, recording) if args.dispatch == "pipeline"
                  else play(cell, book, jobs, list(range(1, products + 1)), agents, recording))
        entries = played_records(played)
        # A pipelined plan is timed from the run's start; the others from their product's.
        starts = {p.product: 0.0 if args.dispatch == "pipeline" else p.start for p in played}
        planned = planned_bars(entries, starts)
        length = max([cell.data.time, *(bar.end for bar in planned)])
        log_gantt(recording, agents, executed_bars(entries), planned, length)
        style_product_series(recording, agents)
        recording.send_blueprint(playback_blueprint(agents, length))
        return played, entries

    planned_makespan = (planned_cycle if args.dispatch == "pipeline" else planned_cycle * products)
    started = time.perf_counter()
    with atomic_outputs([args.rrd, *([args.video] if args.video is not None else [])], inputs) as pending:
        with (atomic_folder(args.pictures, "--pictures") if args.pictures is not None else nullcontext()) as pictures, \
                filmed(cell, pending[1:], args.video_fps, args.video_speed, pictures, planned_makespan) as film:
            played, records = write_recording(pending[0], PLAYBACK_APPLICATION_ID, record)
    wall_time = time.perf_counter() - started
    never = [{"product": p.product, "label": job.label, "sub_action": job.sub_action, "agents": list(job.agents)}
             for p in played for job, executions in zip(planned_of(p.product), p.jobs) if not executions]
    makespan = max(p.end for p in played) - min(p.start for p in played)
    if args.json:
        print(json_text({
            "dispatch": args.dispatch, "products": products, "completed": sum(p.complete for p in played),
            "in_box": sum(p.in_box for p in played), "cycle_times": [p.cycle_time for p in played],
            "planned_cycle_time": planned_cycle, "makespan": makespan, "planned_makespan": planned_makespan,
            "sim_time": float(cell.data.time), "wall_time": wall_time,
            **({"video": {"file": args.video, "frames": film["frames"], "fps": args.video_fps,
                          "speed": args.video_speed, "length": film["frames"] / args.video_fps,
                          "wall_time": film["wall_time"]}} if "frames" in film else {}),
            **({"pictures": {"folder": args.pictures, "count": film["pictures"]}} if "pictures" in film else {}),
            "steps": records, "never_started": never,
            "problems": [{"product": p.product, "problems": p.problems} for p in played if p.problems],
        }))
    else:
        print(f"\n{'product':<9}{'cycle s':>9}{'planned s':>11}  " + "".join(f"{a + ' wait s':>15}" for a in agents)
              + "  result")
        for p in played:
            waits = p.wait_times(agents)
            print(f"{p.product:<9}{p.cycle_time:>9.2f}{planned_cycle_of(p.product):>11.2f}  "
                  + "".join(f"{waits[a]:>15.2f}" for a in agents) + f"  {p.verdict}")
        print(f"all {products} product(s): {makespan:.2f} s from the first start to the last end, planned "
              f"{planned_makespan:.2f} s")
        for record in records:
            if not record["ok"]:
                print(f"    product {record['product']} {record['label']} {record['agent']} "
                      f"{record['sub_action']}: {record['cause']}: {record['detail']}")
        for job in never:
            print(f"    product {job['product']} {job['label']} {' + '.join(job['agents'])} {job['sub_action']}: "
                  "never started (what it waits for failed)")
        print(real_time(cell.data.time, wall_time))
        if "pictures" in film:
            print(f"{film['pictures']} pictures written to {args.pictures}")
        if "frames" in film:
            print(f"video written to {args.video}: {film['frames']} frames, {film['frames'] / args.video_fps:.1f} s "
                  f"at {args.video_fps:g} frames/s ({args.video_speed:g}x real time), rendered in "
                  f"{film['wall_time']:.0f} s of the wall time (pictures included)")
        print(f"recording written to {args.rrd}: open it with `rerun {args.rrd}`")
    return 0 if all(p.ok for p in played) else 1
