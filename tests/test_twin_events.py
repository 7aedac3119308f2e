"""The event-driven twin (twin/events.py): its exact optimum against the CP-SAT model of the same
workflow (tests/cpsat_schedule.py: one product of scheduler/pipeline.py's model), on the shaker and
on generated workflows; never longer than the synchronous optimum; its schedules feasible;
schedule files checked entry by entry."""

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cpsat_schedule import cpsat_optimum
from scheduler.cli import main
from scheduler.play_command import read_event_schedule
from scheduler.policy_iteration import reference_optimum
from scheduler_workflows import compile_shape, durations_for
from strategies import layered_shapes
from twin.durations import RewardModel, read_durations, reward_model
from twin.errors import InadmissibleActionError, YumiCellError
from twin.event_env import EventTwinEnv
from twin.events import EventSchedule, EventTwin
from twin.mdp import Option, compile_workflow

ROOT = Path(__file__).resolve().parents[1]
SHAKER = ROOT / "assets" / "products" / "shaker" / "workflow.drawio"
THESIS = ROOT / "assets" / "products" / "shaker" / "reference.toml"
CALIBRATED = ROOT / "assets" / "products" / "shaker" / "calibrated.toml"
# Table 5.1's means have four decimals: in units of 0.1 ms CP-SAT's integers hold them exactly.
TABLE_SCALE = 10_000


def _shaker(durations: Path):
    mdp = compile_workflow(SHAKER)
    rewards = reward_model(mdp, read_durations(durations))
    return mdp, rewards, EventTwin(mdp, rewards)


def _shortest_synchronous_cycle(mdp, rewards) -> float:
    """The shortest cycle over every path of the synchronous MDP (it is acyclic)."""
    @cache
    def rest(state: int) -> float:
        if state == mdp.absorbing_state:
            return 0.0
        return min(float(rewards.expected_duration[a]) + rest(int(mdp.successor[state, a]))
                   for a in mdp.admissible_actions(state))
    return rest(mdp.initial_state)


def _assert_feasible(schedule: EventSchedule, twin: EventTwin) -> None:
    """Checked from the entries alone: durations from the table, each waits for what it names, a
    sub-agent does one thing at a time."""
    for entry in schedule.entries:
        assert entry.end - entry.start == pytest.approx(max(twin.means[(entry.sub_action, a)] for a in entry.agents))
        for k in entry.after:
            assert entry.start >= schedule.entries[k].end - 1e-9
    agents = {a for e in schedule.entries for a in e.agents}
    for agent in agents:
        mine = sorted((e.start, e.end) for e in schedule.entries if agent in e.agents)
        assert all(end <= nxt + 1e-9 for (_, end), (nxt, _) in zip(mine, mine[1:])), agent


@pytest.mark.parametrize("durations", [THESIS, CALIBRATED])
def test_the_shaker_event_optimum_equals_the_cpsat_model(durations: Path) -> None:
    mdp, rewards, twin = _shaker(durations)
    schedule = twin.optimal_schedule()
    assert schedule.cycle_time == pytest.approx(cpsat_optimum(mdp.graph, twin.means, TABLE_SCALE), abs=1e-6)
    _assert_feasible(schedule, twin)
    assert schedule.cycle_time < reference_optimum(mdp, rewards).cycle_time
    # Every sub-action of one way through the workflow, once: 11 of the shaker's 13 panels.
    assert len(schedule.entries) == 11


def test_at_the_table_5_1_means_event_dispatch_saves_2_1_seconds() -> None:
    mdp, rewards, twin = _shaker(THESIS)
    assert twin.optimal_schedule().cycle_time == pytest.approx(41.4705, abs=1e-6)
    assert reference_optimum(mdp, rewards).cycle_time == pytest.approx(43.57, abs=1e-6)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(shape=layered_shapes(max_branches=3, max_arms=3, max_arm_length=2),
       means=st.lists(st.integers(1, 9), min_size=64, max_size=64))
def test_on_generated_workflows_the_search_equals_cpsat_and_never_loses_to_steps(shape, means, tmp_path) -> None:
    mdp = compile_shape(shape, tmp_path)
    names = sorted({(mdp.sub_actions[i], agent) for row in mdp.action_table
                    for i, agent in zip(row, mdp.sub_agents) if i})
    lookup = {key: float(means[n % len(means)]) for n, key in enumerate(names)}
    rewards = durations_for(mdp, tmp_path, lambda name, agent: lookup[(name, agent)], 0.0)
    twin = EventTwin(mdp, rewards)
    schedule = twin.optimal_schedule()
    assert schedule.cycle_time == pytest.approx(cpsat_optimum(mdp.graph, twin.means, 1), abs=1e-9)
    assert schedule.cycle_time <= _shortest_synchronous_cycle(mdp, rewards) + 1e-9
    _assert_feasible(schedule, twin)


def test_bimanual_sub_actions_have_one_entry_per_arm_in_the_json(capsys) -> None:
    assert main(["plan", str(SHAKER), "--durations", str(THESIS), "--dispatch", "event", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["dispatch"] == "event"
    assert result["cycle_time"] == pytest.approx(41.4705, abs=1e-6)
    assert result["synchronous_cycle_time"] == pytest.approx(43.57, abs=1e-6)
    screw = [e for e in result["schedule"] if e["sub_action"] == "Screw_C1"]
    assert sorted(e["agent"] for e in screw) == ["YuMiL", "YuMiR"]
    assert screw[0]["start"] == screw[1]["start"] and screw[0]["end"] == screw[1]["end"]
    assert set(result["schedule"][0]) == {"agent", "sub_action", "start", "end"}


def test_plan_prints_each_agents_sub_actions_and_the_gain(capsys) -> None:
    assert main(["plan", str(SHAKER), "--durations", str(THESIS), "--dispatch", "event"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split() == ["Sub-agent", "Sub-action", "Start", "[s]", "End", "[s]", "Together", "with"]
    assert "41.4705 s event-driven" in out and "synchronous 43.5700 s (-4.8 %)" in out
    assert any(line.split()[:2] == ["Human", "Screw_C2"] for line in out.splitlines())


def test_a_schedule_file_is_replayed_and_a_premature_entry_refused(tmp_path: Path) -> None:
    _, _, twin = _shaker(THESIS)
    schedule = twin.optimal_schedule()
    path = tmp_path / "event.json"
    entries = schedule.to_json()
    path.write_text(json.dumps({"dispatch": "event", "schedule": entries}), encoding="utf-8")
    assert read_event_schedule(path, twin).entries == schedule.entries
    late = [dict(e, start=e["start"] + 1.0) for e in entries]  # all a second later: still feasible
    path.write_text(json.dumps({"dispatch": "event", "schedule": late}), encoding="utf-8")
    assert read_event_schedule(path, twin).cycle_time == pytest.approx(schedule.cycle_time)
    third = sorted({e["start"] for e in entries})[2]
    early = [dict(e, start=e["start"] - 0.5) if e["start"] == third else e for e in entries]
    path.write_text(json.dumps({"dispatch": "event", "schedule": early}), encoding="utf-8")
    with pytest.raises(YumiCellError, match=rf"^{path}: entry \d+ \(.* at [\d.]+ s\) cannot start then"):
        read_event_schedule(path, twin)
    path.write_text(json.dumps({"dispatch": "event", "schedule": entries[:-1]}), encoding="utf-8")
    with pytest.raises(YumiCellError, match="ends before the product is assembled"):
        read_event_schedule(path, twin)


def test_a_search_larger_than_the_limit_is_a_one_line_error(capsys) -> None:
    code = main(["plan", str(SHAKER), "--durations", str(THESIS), "--dispatch", "event",
                 "--max-search-states", "50"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"yumi-cell plan: error: the event-driven search of {SHAKER} passed 50 states; raise the "
                   "limit with --max-search-states N or plan with --dispatch steps")


def _followed(env: EventTwinEnv, twin: EventTwin) -> tuple[float, list[tuple[Option, ...]], list[Option]]:
    """One product of `env`, each decision the exact search's from the state it is in: its return,
    the decisions and the sub-actions that ended, in order."""
    timestep, total, taken, ended = env.reset(), 0.0, [], []
    while not timestep.last():
        observation = timestep.observation
        decision = twin.best_decision(twin.state_after(observation.positions, observation.running))
        taken.append(decision)
        timestep = env.step(decision)
        total += timestep.reward
        assert env.ended  # a step runs until a sub-action ends
        ended += [e.option for e in env.ended]
    return total, taken, ended


def test_the_event_environment_decides_whenever_a_sub_action_ends_and_returns_the_cycle_time() -> None:
    mdp, rewards, twin = _shaker(CALIBRATED)
    exact = RewardModel(mean=rewards.mean, std=np.zeros_like(rewards.std))  # every draw its mean
    env = EventTwinEnv(mdp, exact, seed=0)
    total, taken, ended = _followed(env, EventTwin(mdp, exact))
    # Deciding event by event from each state reaches the search's optimum of the whole product.
    assert -total == pytest.approx(twin.optimal_schedule().cycle_time) == pytest.approx(env.clock)
    started = [option for decision in taken for option in decision]
    assert len(started) == len(twin.optimal_schedule().entries) and sorted(map(id, ended)) == sorted(map(id, started))
    assert () in taken  # waiting for the next end is a decision too, while something runs
    with pytest.raises(InadmissibleActionError, match="may not start"):
        env.reset()
        env.step((started[-1],))  # the last sub-action (Place_inBox) before anything is built


def test_a_decision_from_a_running_state_expects_what_runs_to_end_when_its_estimate_is_up() -> None:
    mdp, rewards, twin = _shaker(CALIBRATED)
    first = twin.best_decision(twin.initial)
    # At the start, the search's decision is what its optimal schedule starts at time 0.
    assert {(o.panel.name, o.group) for o in first} == {
        (e.sub_action, e.agents) for e in twin.optimal_schedule().entries if e.start == 0.0}
    option = first[0]
    partway = twin.state_after(twin.initial[0], ((option, 1.0),))
    assert partway[1] == ((option, pytest.approx(twin.duration(option) - 1.0)),)
    # One that has run past its estimate is expected to end at once (the search's time resolution).
    overrun = twin.state_after(twin.initial[0], ((option, 2.0 * twin.duration(option)),))
    assert 0.0 < overrun[1][0][1] <= 1e-9
    assert all(set(o.group).isdisjoint(option.group) for o in twin.best_decision(overrun))
