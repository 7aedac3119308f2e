"""Several products through the cell at once: the fixtures a product holds, read from its files, and
the CP-SAT schedule of N products sharing the sub-agents and those fixtures (`plan --dispatch pipeline`)."""

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from conftest import CALIBRATED
from cell.product import load_product
from cell.resources import ArmRules, FixtureHold, arm_rules, fixture_holds, shared_elements, shared_zone_work
from scheduler.cli import main
from scheduler.pipeline import (TAKT_RESOLUTION, PipelineEntry, PipelineSchedule, conflict, held_fixtures, periodic_schedule,
                                pipeline_schedule, repeat_shift)
from scheduler.pipeline_command import PlannedPipeline, plan_products
from scheduler.play_command import planned_pipeline
from twin.durations import read_durations, reward_model
from twin.events import EventTwin

# The durations issue 23's own CP-SAT model was solved with, and what it proved (s). Its fixtures:
# the caps support and the hand press only.
ISSUE_DURATIONS = Path(__file__).parent / "data" / "shaker_durations_issue_23.toml"
ISSUE_MAKESPANS = {1: 38.87, 2: 66.06, 3: 92.71}
ISSUE_FIXTURES = ("caps_support", "hand_press")


@pytest.fixture(scope="module")
def shaker():
    return load_product()


def _means(product, durations: Path) -> dict[tuple[str, str], float]:
    rewards = reward_model(product.mdp, read_durations(durations))
    return {key: mean for key, (mean, _) in rewards.per_sub_action(product.mdp).items()}


def _plan(product, durations: Path, products: int, copies: dict[str, int] | None = None,
          issue_model: bool = False) -> PipelineSchedule:
    """The pipeline of the product's data; with `issue_model`, of the issue's fixture model instead."""
    holds = fixture_holds(product.skills, product.layout, product.mdp.graph)
    rules = arm_rules(product.skills, product.layout, product.mdp.graph)
    if issue_model:
        holds, rules = tuple(h for h in holds if h.fixture in ISSUE_FIXTURES), ArmRules()
    return pipeline_schedule(product.mdp.graph, _means(product, durations), product.mdp.sub_agents, holds,
                             products, copies or {}, rules=rules)[0]


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] - 1e-9 and b[0] < a[1] - 1e-9


def test_the_fixtures_a_product_holds_follow_from_its_files(shaker) -> None:
    # The upper part stands on the caps support from Place_C1 until the human takes it to screw it
    # on the glass; the hand press is worked on the glass until Press_Glass ends (its freed_at); the
    # glass set back into its warehouse cell holds the warehouse until the shaker is boxed, and the
    # manual put into a glass, the upper part screwed on one, is work there.
    assert fixture_holds(shaker.skills, shaker.layout, shaker.mdp.graph) == (
        FixtureHold("caps_support", "Place_C1", "Screw_C2", False),
        FixtureHold("cell.glasses", "Press_Glass", "Place_inBox", False, ("Place_Manual", "Screw_C2")),
        FixtureHold("hand_press", "Place_Glass", "Press_Glass", True))
    bracket = load_product("bracket")
    assert fixture_holds(bracket.skills, bracket.layout, bracket.mdp.graph) == (
        FixtureHold("jig", "Place_Housing", "Place_inBox", False),)


def test_a_fixture_freed_as_its_piece_is_taken_by_default(shaker_copy: Path) -> None:
    product_file = shaker_copy / "product.toml"
    text = product_file.read_text(encoding="utf-8")
    assert 'freed_at = "end"\n' in text
    product_file.write_text(text.replace('freed_at = "end"\n', ""), encoding="utf-8")
    product = load_product(shaker_copy)
    holds = fixture_holds(product.skills, product.layout, product.mdp.graph)
    assert [(h.fixture, h.freed_at_end) for h in holds] == [
        ("caps_support", False), ("cell.glasses", False), ("hand_press", False)]


def test_one_product_alone_is_the_event_driven_optimum(shaker) -> None:
    twin = EventTwin(shaker.mdp, reward_model(shaker.mdp, read_durations(CALIBRATED)))
    schedule = _plan(shaker, CALIBRATED, 1)
    assert schedule.optimal
    # The search works in whole milliseconds.
    assert schedule.makespan == pytest.approx(twin.optimal_schedule().cycle_time, abs=0.002 * 11)


@pytest.fixture(scope="module")
def two_shakers(shaker) -> PipelineSchedule:
    return _plan(shaker, ISSUE_DURATIONS, 2)


def test_the_issue_fixture_model_gives_the_issue_optimum(shaker) -> None:
    # The same search with the issue's fixtures alone (no warehouse hold, no work between the arms)
    # proves what its independent model proved.
    schedule = _plan(shaker, ISSUE_DURATIONS, 2, issue_model=True)
    assert schedule.optimal and schedule.makespan == pytest.approx(ISSUE_MAKESPANS[2], abs=0.01)


def test_two_shakers_share_the_fixtures_and_the_space_between_the_arms(shaker, two_shakers) -> None:
    schedule = two_shakers
    zone = shared_zone_work(shaker.skills, shaker.layout, shaker.mdp.graph)
    holds = fixture_holds(shaker.skills, shaker.layout, shaker.mdp.graph)
    # More constraints than the issue's model: no shorter than its optimum, proven optimal, and the
    # products still overlap.
    assert schedule.optimal and schedule.makespan == pytest.approx(69.926, abs=0.001)
    assert ISSUE_MAKESPANS[2] <= schedule.makespan < 2 * ISSUE_MAKESPANS[1] - 5.0
    for hold in holds:
        first, second = ((h.start, h.end) for h in schedule.holds if h.fixture == hold.fixture)
        assert not _overlap(first, second), hold.fixture
        # No product works at a warehouse the other holds.
        for entry in (e for e in schedule.entries if e.sub_action in hold.worked_by):
            other = next(h for h in schedule.holds if h.fixture == hold.fixture and h.product != entry.product)
            assert not _overlap((entry.start, entry.end), (other.start, other.end)), entry
    for agent in shaker.mdp.sub_agents:
        spans = sorted((e.start, e.end) for e in schedule.entries if agent in e.agents)
        assert all(not _overlap(a, b) for a, b in zip(spans, spans[1:])), agent
    between = sorted((e.start, e.end) for e in schedule.entries if any((e.sub_action, a) in zone for a in e.agents))
    assert len(between) >= 8 and all(not _overlap(a, b) for a, b in zip(between, between[1:]))
    # Each product's sub-actions in the order its workflow allows: its upper part screwed on last but boxing.
    for k in (1, 2):
        order = [e.sub_action for e in sorted(schedule.entries, key=lambda e: e.start) if e.product == k]
        assert order[-2:] == ["Screw_C2", "Place_inBox"] and order.index("Place_C1") < order.index("Screw_C1")


def test_the_arms_work_one_at_a_time_where_both_reach(shaker) -> None:
    # The caps support and the manuals' warehouse are the shaker's elements that both arms reach.
    assert set(shared_elements(shaker.layout)) == {"caps_support", "manuals"}
    zone = shared_zone_work(shaker.skills, shaker.layout, shaker.mdp.graph)
    assert {("Place_C2", "YuMiR"), ("Manual_ready", "YuMiR"), ("Place_Manual", "YuMiL"), ("Press_Filter", "YuMiL"),
            ("Press_VortexFilter", "YuMiR")} <= zone
    # The glasses' warehouse and the hand press are the left arm's alone, the box too.
    assert not {("Press_Glass", "YuMiL"), ("Place_inBox", "YuMiL")} & zone


def test_a_loose_piece_goes_in_after_a_robot_has_moved_what_it_rests_on(shaker, two_shakers) -> None:
    # The manual stays loose in the glass; the left arm's Press_Glass drags the glass out from under
    # the ram (in the cell the manual fell over in it), a human carries it upright.
    rules = arm_rules(shaker.skills, shaker.layout, shaker.mdp.graph)
    assert ("Place_Manual", "Press_Glass") in rules.loose_after
    assert all(loose != "Place_Glass" for loose, _ in rules.loose_after)  # the glass is pressed onto its foot
    for k in (1, 2):
        own = {e.sub_action: e for e in two_shakers.entries if e.product == k}
        if own["Press_Glass"].agents == ("YuMiL",):
            assert own["Place_Manual"].start >= own["Press_Glass"].end - 1e-9


def test_a_schedule_that_sets_the_manual_in_before_the_arm_moves_the_glass_is_a_conflict(shaker) -> None:
    rules = arm_rules(shaker.skills, shaker.layout, shaker.mdp.graph)

    def schedule(press_by: tuple[str, ...]) -> PipelineSchedule:
        entries = (PipelineEntry(1, ("YuMiL",), "Place_Manual", 0.0, 5.0, 0, 0),
                   PipelineEntry(1, press_by, "Press_Glass", 5.0, 15.0, 1, 1))
        return PipelineSchedule(1, entries, (), 15.0, None, False)

    assert "Place_Manual at 0 s comes before the end of its YuMiL Press_Glass" in conflict(
        schedule(("YuMiL",)), (), rules, {})
    assert conflict(schedule(("Human",)), (), rules, {}) is None  # a human carries it upright


def test_the_cell_plays_a_pipeline_waiting_on_the_fixtures_as_planned(shaker, two_shakers) -> None:
    holds = fixture_holds(shaker.skills, shaker.layout, shaker.mdp.graph)
    zone = shared_zone_work(shaker.skills, shaker.layout, shaker.mdp.graph)
    rewards = reward_model(shaker.mdp, read_durations(ISSUE_DURATIONS))
    jobs = planned_pipeline(shaker.mdp, rewards, PlannedPipeline(two_shakers, holds, arm_rules(shaker.skills, shaker.layout, shaker.mdp.graph),
                                                          shaker.layout.fixture_copies), seed=0)

    def index(product: int, name: str) -> int:
        return next(k for k, job in enumerate(jobs) if job.product == product and job.sub_action == name)

    # Product 2's upper part starts on the caps support once product 1's is being taken away, its
    # glass goes on the press once product 1's Press_Glass has ended.
    assert index(1, "Screw_C2") in jobs[index(2, "Place_C1")].after_start
    assert index(1, "Press_Glass") in jobs[index(2, "Place_Glass")].after
    # Product 2's glass goes back into its warehouse cell once product 1's shaker is being boxed.
    assert index(1, "Place_inBox") in jobs[index(2, "Press_Glass")].after_start
    # Between the arms, each job waits for the one planned before it there.
    between = [k for k, job in enumerate(jobs) if any((job.sub_action, a) in zone for a in job.agents)]
    assert all(previous in jobs[k].after for previous, k in zip(between, between[1:]))
    # Within a product: what completes its inputs; across them: each sub-agent's previous job.
    assert index(2, "Place_C2") in jobs[index(2, "Press_Leash")].after
    for k, job in enumerate(jobs):
        earlier = [j for j in range(k) if set(jobs[j].agents) & set(job.agents)]
        if earlier:
            assert earlier[-1] in job.after, job
    # The human's durations drawn per product, each product's own.
    assert all(set(job.human_seconds) == ({job.product} if "Human" in job.agents else set()) for job in jobs)


def test_a_second_caps_support_lets_two_products_hold_one_at_once(shaker) -> None:
    # Where the caps support sets the pace (the issue's model), a second one buys seconds.
    one = _plan(shaker, ISSUE_DURATIONS, 2, issue_model=True)
    two = _plan(shaker, ISSUE_DURATIONS, 2, {"caps_support": 2}, issue_model=True)
    holds = [(h.start, h.end) for h in two.holds if h.fixture == "caps_support"]
    assert _overlap(*holds)
    assert two.makespan < one.makespan - 1.0


def test_copies_of_a_schedule_are_shifted_as_little_as_their_resources_allow() -> None:
    # One resource busy 0-3 and 5-6 of a 10 s schedule: a copy shifted 1 to 5 s meets one of them.
    assert repeat_shift({"r": [(0, 3), (5, 6)]}, {}, 2, 10) == 6
    assert repeat_shift({"r": [(0, 3), (5, 6)]}, {"r": 2}, 2, 10) == 1
    assert repeat_shift({"r": [(0, 10)]}, {}, 3, 10) == 10


def test_plan_pipeline_prints_its_json(capsys) -> None:
    assert main(["plan", "--products", "1", "--dispatch", "pipeline", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["dispatch"] == "pipeline" and result["products"] == 1 and result["optimal"]
    assert result["makespan"] == result["bound"] == result["one_at_a_time"]["makespan"]
    assert result["takt"] is None and result["throughput_per_hour"] == pytest.approx(3600 / result["makespan"])
    assert {"product", "agent", "sub_action", "start", "end"} == set(result["schedule"][0])
    assert set(result["utilisation"]) == {"YuMiR", "YuMiL", "Human", "caps_support", "cell.glasses", "hand_press"}
    assert max(e["end"] for e in result["schedule"]) == pytest.approx(result["makespan"])


@pytest.mark.parametrize("argv, message", [
    (["--products", "7", "--dispatch", "pipeline"], "--products: the shaker's warehouses and the box hold 6 products"),
    (["--products", "2"], "--products: one product is planned at a time but with --dispatch pipeline"),
])
def test_plan_pipeline_refuses_a_count_it_cannot_plan(capsys, argv, message) -> None:
    assert main(["plan", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_periodic_schedule_repeated_every_takt_keeps_to_what_the_products_share() -> None:
    bracket = load_product("bracket")
    graph, agents = bracket.mdp.graph, bracket.mdp.sub_agents
    durations = bracket.files.calibrated
    planned = plan_products(bracket, reward_model(bracket.mdp, read_durations(durations)), 1, 10.0)
    periodic = periodic_schedule(graph, _means(bracket, durations), agents, planned.holds, planned.copies,
                                 planned.rules, planned.alone)
    assert periodic.optimal and periodic.bound <= periodic.takt <= periodic.bound + TAKT_RESOLUTION + 1e-9
    assert periodic.takt < planned.alone.makespan - 1.0  # the products overlap

    def repeated(takt: float) -> PipelineSchedule:
        copies = math.ceil(periodic.span / takt) + 1
        entries = [replace(e, product=k + 1, start=e.start + k * takt, end=e.end + k * takt)
                   for k in range(copies) for e in periodic.entries]
        return PipelineSchedule(copies, tuple(entries), held_fixtures(entries, planned.holds),
                                max(e.end for e in entries), None, False)

    assert conflict(repeated(periodic.takt), planned.holds, planned.rules, planned.copies) is None
    # Below the bound no schedule repeats, this one neither.
    assert conflict(repeated(periodic.bound - 0.1), planned.holds, planned.rules, planned.copies) is not None
