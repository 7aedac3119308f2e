"""Several products through the cell at once: the fixtures a product holds, read from its files, and
the CP-SAT schedule of N products sharing the sub-agents and those fixtures (`plan --dispatch pipeline`)."""

import json
from pathlib import Path

import pytest

from conftest import CALIBRATED
from cell.product import load_product
from cell.resources import FixtureHold, fixture_holds
from scheduler.cli import main
from scheduler.pipeline import PipelineSchedule, pipeline_schedule, repeat_shift
from scheduler.pipeline_command import PlannedPipeline
from scheduler.play_command import planned_pipeline
from twin.durations import read_durations, reward_model
from twin.events import EventTwin

# The durations issue 23's own CP-SAT model was solved with, and what it proved (s).
ISSUE_DURATIONS = Path(__file__).parent / "data" / "shaker_durations_issue_23.toml"
ISSUE_MAKESPANS = {1: 38.87, 2: 66.06}


@pytest.fixture(scope="module")
def shaker():
    return load_product()


def _means(product, durations: Path) -> dict[tuple[str, str], float]:
    rewards = reward_model(product.mdp, read_durations(durations))
    return {key: mean for key, (mean, _) in rewards.per_sub_action(product.mdp).items()}


def _plan(product, durations: Path, products: int, copies: dict[str, int] | None = None) -> PipelineSchedule:
    holds = fixture_holds(product.skills, product.layout, product.mdp.graph)
    return pipeline_schedule(product.mdp.graph, _means(product, durations), product.mdp.sub_agents, holds,
                             products, copies or {})[0]


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] - 1e-9 and b[0] < a[1] - 1e-9


def test_the_fixtures_a_product_holds_follow_from_its_files(shaker) -> None:
    # The upper part stands on the caps support from Place_C1 until the human takes it to screw it
    # on the glass; the hand press is worked on the glass until Press_Glass ends (its freed_at).
    assert fixture_holds(shaker.skills, shaker.layout, shaker.mdp.graph) == (
        FixtureHold("caps_support", "Place_C1", "Screw_C2", False),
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
    assert [(h.fixture, h.freed_at_end) for h in holds] == [("caps_support", False), ("hand_press", False)]


def test_one_product_alone_is_the_event_driven_optimum(shaker) -> None:
    twin = EventTwin(shaker.mdp, reward_model(shaker.mdp, read_durations(CALIBRATED)))
    schedule = _plan(shaker, CALIBRATED, 1)
    assert schedule.optimal
    # The search works in whole milliseconds.
    assert schedule.makespan == pytest.approx(twin.optimal_schedule().cycle_time, abs=0.002 * 11)


@pytest.fixture(scope="module")
def two_shakers(shaker) -> PipelineSchedule:
    return _plan(shaker, ISSUE_DURATIONS, 2)


def test_two_shakers_share_the_caps_support_and_the_press_one_after_the_other(shaker, two_shakers) -> None:
    schedule = two_shakers
    # The issue's independent model, with the same fixture holds, proved 66.06 s.
    assert schedule.optimal and schedule.makespan == pytest.approx(ISSUE_MAKESPANS[2], abs=0.01)
    assert schedule.makespan < 2 * ISSUE_MAKESPANS[1] - 5.0  # the products do overlap
    for fixture in ("caps_support", "hand_press"):
        first, second = ((h.start, h.end) for h in schedule.holds if h.fixture == fixture)
        assert not _overlap(first, second), fixture
    for agent in shaker.mdp.sub_agents:
        spans = sorted((e.start, e.end) for e in schedule.entries if agent in e.agents)
        assert all(not _overlap(a, b) for a, b in zip(spans, spans[1:])), agent
    # Each product's sub-actions in the order its workflow allows: its upper part screwed on last but boxing.
    for k in (1, 2):
        order = [e.sub_action for e in sorted(schedule.entries, key=lambda e: e.start) if e.product == k]
        assert order[-2:] == ["Screw_C2", "Place_inBox"] and order.index("Place_C1") < order.index("Screw_C1")


def test_the_cell_plays_a_pipeline_waiting_on_the_fixtures_as_planned(shaker, two_shakers) -> None:
    holds = fixture_holds(shaker.skills, shaker.layout, shaker.mdp.graph)
    rewards = reward_model(shaker.mdp, read_durations(ISSUE_DURATIONS))
    jobs = planned_pipeline(shaker.mdp, rewards, PlannedPipeline(two_shakers, two_shakers, holds), seed=0)

    def index(product: int, name: str) -> int:
        return next(k for k, job in enumerate(jobs) if job.product == product and job.sub_action == name)

    # Product 2's upper part starts on the caps support once product 1's is being taken away, its
    # glass goes on the press once product 1's Press_Glass has ended.
    assert index(1, "Screw_C2") in jobs[index(2, "Place_C1")].after_start
    assert index(1, "Press_Glass") in jobs[index(2, "Place_Glass")].after
    # Within a product: what completes its inputs; across them: each sub-agent's previous job.
    assert index(2, "Place_C2") in jobs[index(2, "Press_Leash")].after
    for k, job in enumerate(jobs):
        earlier = [j for j in range(k) if set(jobs[j].agents) & set(job.agents)]
        if earlier:
            assert earlier[-1] in job.after, job
    # The human's durations drawn per product, each product's own.
    assert all(set(job.human_seconds) == ({job.product} if "Human" in job.agents else set()) for job in jobs)


def test_a_second_caps_support_lets_two_products_hold_one_at_once(shaker, two_shakers) -> None:
    one = two_shakers
    two = _plan(shaker, ISSUE_DURATIONS, 2, {"caps_support": 2})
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
    assert set(result["utilisation"]) == {"YuMiR", "YuMiL", "Human", "caps_support", "hand_press"}
    assert max(e["end"] for e in result["schedule"]) == pytest.approx(result["makespan"])


@pytest.mark.parametrize("argv, message", [
    (["--products", "7", "--dispatch", "pipeline"], "--products: the shaker's warehouses and the box hold 6 products"),
    (["--products", "2"], "--products: one product is planned at a time but with --dispatch pipeline"),
])
def test_plan_pipeline_refuses_a_count_it_cannot_plan(capsys, argv, message) -> None:
    assert main(["plan", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
