"""The physics cell as a learning environment (issue 19, cell/env.py): the twin's interface, each
step executed in the cell from the WIP the episode built, a product per episode, failures scrapping
the product and counted, and learning in it through `yumi-cell train --env cell`."""

import json
from pathlib import Path

import pytest

from cell.env import CellEnv, CellEventEnv
from cell.executor import Job, job_events
from cell.product import load_product
from cell.simulation import CellSim
from scheduler.cli import main
from scheduler.event_learning import EventLearner
from scheduler.model_based import DurationEstimates
from scheduler.policy_iteration import reference_optimum
from twin.durations import read_durations, reward_model
from twin.env import AssemblyEnv
from twin.errors import InadmissibleActionError
from twin.events import EventTwin

BRACKET = load_product("bracket")
BRACKET_DURATIONS = Path(__file__).resolve().parent.parent / "assets" / "products" / "bracket" / "calibrated.toml"


@pytest.fixture(scope="module")
def bracket_cell() -> CellSim:
    return CellSim(BRACKET.layout, BRACKET.agents)


@pytest.fixture(scope="module")
def rewards():
    return reward_model(BRACKET.mdp, read_durations(BRACKET_DURATIONS))


def _env(cell: CellSim, rewards, capacity: int = 4, seed: int = 0) -> CellEnv:
    return CellEnv(BRACKET.mdp, rewards, cell, BRACKET.skills, capacity, failure_cost=100.0, seed=seed)


def test_an_inadmissible_action_is_refused_with_the_twins_error(bracket_cell, rewards) -> None:
    mdp = BRACKET.mdp
    env, twin = _env(bracket_cell, rewards), AssemblyEnv(mdp, rewards, seed=0)
    env.reset(), twin.reset()
    refused = next(a for a in range(mdp.n_actions) if mdp.successor[mdp.initial_state, a] < 0)
    with pytest.raises(InadmissibleActionError) as in_cell:
        env.step(refused)
    with pytest.raises(InadmissibleActionError) as in_twin:
        twin.step(refused)
    assert str(in_cell.value) == str(in_twin.value)
    assert env.sim_time == 0.0  # nothing ran


def test_two_episodes_build_two_products_in_the_cell_the_second_after_a_refill(bracket_cell, rewards) -> None:
    mdp = BRACKET.mdp
    path = reference_optimum(mdp, rewards).path
    env = _env(bracket_cell, rewards, capacity=1)
    for episode in (1, 2):
        step = env.reset()
        total = 0.0
        for action in path:
            assert step.observation != mdp.absorbing_state
            step = env.step(action)
            total += step.reward
            # Each step reports every sub-agent's executed duration, the step's time the longest.
            assert step.reward == pytest.approx(-env.last_durations.max())
        assert step.last() and step.observation == mdp.absorbing_state
        assert env.product == 1 and env.episodes == episode  # one cell: refilled for the second
        assert 10.0 < -total < 40.0  # the bracket's 22 s, give or take what the cell did
    assert not env.failures
    assert env.sim_time == pytest.approx(-2 * total, rel=0.3)


def test_a_failed_sub_action_ends_the_episode_is_counted_and_the_next_takes_the_next_cells(
        bracket_cell, rewards) -> None:
    mdp = BRACKET.mdp
    env = _env(bracket_cell, rewards)
    env.reset()
    action = reference_optimum(mdp, rewards).path[0]
    robot = next((k, index) for k, index in enumerate(mdp.action_table[action])
                 if index and bracket_cell.agents.side(mdp.sub_agents[k]) is not None)
    agent, name = mdp.sub_agents[robot[0]], mdp.sub_actions[robot[1]]
    # What the arm picks is not where it should be: each piece of its sub-action lifted 0.3 m away.
    moved = [bracket_cell.piece_body(piece, env.product, agent) for piece in BRACKET.skills.sub_action(name).pieces]
    before = [float(bracket_cell.data.xpos[body][2]) for body in moved]
    for body in moved:
        address = bracket_cell.model.jnt_qposadr[bracket_cell.model.body_jntadr[body]]
        bracket_cell.data.qpos[address + 2] += 0.3
    bracket_cell.forward()
    step = env.step(action)
    assert step.last() and step.observation == mdp.absorbing_state
    assert env.failures == {(agent, name): 1}
    # The step's time and the scrapped product's cost.
    assert step.reward == pytest.approx(-env.last_durations.max()) and step.reward <= -100.0
    env.reset()
    assert env.product == 2
    # The scrap cleared away: the cell is as it was before the product began.
    assert [float(bracket_cell.data.xpos[body][2]) for body in moved] == pytest.approx(before, abs=1e-6)


def _event_env(cell: CellSim, rewards, capacity: int = 4) -> CellEventEnv:
    return CellEventEnv(BRACKET.mdp, rewards, cell, BRACKET.skills, capacity, failure_cost=100.0, seed=0)


def test_a_dispatcher_told_of_an_end_starts_its_next_job_in_that_control_tick(bracket_cell, rewards) -> None:
    twin = EventTwin(BRACKET.mdp, rewards)
    first = twin.best_decision(twin.initial)[0]
    robot = next(a for a in first.group if bracket_cell.agents.side(a) is not None)
    bracket_cell.reset()
    events = job_events(bracket_cell, BRACKET.skills, [Job(first.panel.name, first.group)], product=1)
    assert next(events) == {0}
    ended = bracket_cell.data.time
    built = tuple(sorted(first.apply(dict(twin.initial[0])).items()))
    mine = next(o for o in twin.startable((built, ())) if robot in o.group)  # the same arm's next
    assert events.send([Job(mine.panel.name, mine.group)]) == {1}
    results = None
    try:
        next(events)
    except StopIteration as done:
        results = done.value
    assert results[1][0].start == ended and all(e.ok for job in results for e in job)


def test_event_driven_episodes_in_the_cell_build_the_product_deciding_at_every_end(bracket_cell, rewards) -> None:
    env = _event_env(bracket_cell, rewards, capacity=1)
    estimates = DurationEstimates(BRACKET.mdp)
    estimates.start_from(rewards, 3.0)
    learner = EventLearner(BRACKET.mdp, estimates)
    for episode in (1, 2):
        timestep, total, started, ended = env.reset(), 0.0, [], []
        while not timestep.last():
            decision = learner.act(timestep.observation)
            timestep = env.step(decision)
            started, total, ended = started + list(decision), total + timestep.reward, ended + env.ended
        assert env.over and env.products.episodes == episode
        # Every sub-action of the bracket done in the cell, each by its sub-agents, and a decision at each end.
        assert all(e.ok and all(d > 0.0 for d in e.durations.values()) for e in ended)
        assert sorted(map(id, started)) == sorted(id(e.option) for e in ended) and len(started) >= 2
        assert -total == pytest.approx(env.clock) and 10.0 < env.clock < 40.0
    assert not env.products.failures and env.products.sim_time == pytest.approx(2 * env.clock, rel=0.3)


def test_an_event_driven_failure_scraps_the_product_and_is_counted(bracket_cell, rewards) -> None:
    env = _event_env(bracket_cell, rewards)
    env.reset()
    decision = env.twin.best_decision(env.twin.initial)
    option = next(o for o in decision if any(bracket_cell.agents.side(a) is not None for a in o.group))
    agent = next(a for a in option.group if bracket_cell.agents.side(a) is not None)
    moved = [bracket_cell.piece_body(piece, env.products.product, agent)
             for piece in BRACKET.skills.sub_action(option.panel.name).pieces]
    for body in moved:  # what the arm picks is not where it should be
        bracket_cell.data.qpos[bracket_cell.model.jnt_qposadr[bracket_cell.model.body_jntadr[body]] + 2] += 0.3
    bracket_cell.forward()
    timestep = env.step(decision)
    while not timestep.last():
        timestep = env.step(())
    failed = [e for e in env.ended if not e.ok]
    assert env.products.failures == {(agent, option.panel.name): 1} and failed[0].option == option
    assert timestep.reward <= -100.0 and failed[0].durations[agent] >= 100.0  # the failure cost, learned as slow
    env.reset()
    assert env.products.product == 2


def test_train_learns_in_the_cell_and_reports_cell_time_and_failures(tmp_path: Path, capsys) -> None:
    code = main(["train", "--product", "bracket", "--env", "cell", "--algorithm", "model-based",
                 "--episodes", "2", "--seeds", "1", "--jobs", "1", "--prior", str(BRACKET_DURATIONS), "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and result["env"] == "cell" and result["prior_weight"] == 3.0
    # Started from the calibrated table, its greedy policy is the optimum from the first episode on.
    assert result["episodes_to_optimal"] == [1]
    assert result["cell_time"][0] > 2 * 10.0 and result["failures"] == [{}]
    # To the optimum: the first of the two episodes, in cell time and in wall time.
    assert 10.0 < result["cell_time_to_optimal"][0] < result["cell_time"][0]
    assert 0.0 < result["wall_time_to_optimal"][0] < result["wall_time"][0]


def test_the_same_seeds_give_the_same_numbers_in_one_process_in_two_and_on_ray(capsys) -> None:
    """One cell per worker, local processes or a local Ray instance (started in a few seconds)."""
    runs = []
    for where in (["--jobs", "1"], ["--jobs", "2"], ["--jobs", "2", "--ray"]):
        assert main(["train", "--product", "bracket", "--env", "cell", "--algorithm", "q-learning", "--episodes", "2",
                     "--seeds", "2", *where, "--json"]) == 0
        result = json.loads(capsys.readouterr().out)
        runs.append({key: value for key, value in result.items() if not key.startswith("wall_time")})
    assert runs[0] == runs[1] == runs[2]
    assert runs[0]["cell_time"][0] != runs[0]["cell_time"][1]  # two seeds, two different runs


def test_event_driven_learning_reaches_the_event_driven_optimum_in_the_twin(capsys) -> None:
    assert main(["train", "--algorithm", "model-based", "--dispatch", "event", "--episodes", "30", "--seeds", "3",
                 "--jobs", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["dispatch"] == "event" and None not in result["episodes_to_optimal"]
    assert result["final_cycle_time"] == pytest.approx([result["optimal_cycle_time"]] * 3)


def test_event_driven_learning_in_the_cell_builds_its_products_there(capsys) -> None:
    assert main(["train", "--product", "bracket", "--env", "cell", "--algorithm", "model-based", "--dispatch",
                 "event", "--episodes", "2", "--seeds", "1", "--jobs", "1", "--prior", str(BRACKET_DURATIONS),
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes_to_optimal"] == [1] and result["failures"] == [{}]
    # Two brackets of about 22 s each, built event-driven in the cell.
    assert 2 * 15.0 < result["cell_time"][0] < 2 * 40.0


def test_event_driven_learning_is_the_model_based_learners_only(capsys) -> None:
    assert main(["train", "--algorithm", "q-learning", "--dispatch", "event", "--episodes", "2", "--seeds", "1"]) == 2
    assert "--dispatch event: only the model-based learner plans event-driven schedules" in capsys.readouterr().err


def test_the_episodes_recorded_in_the_cell_go_one_after_the_other_beside_the_curves(tmp_path: Path, capsys) -> None:
    import rerun.chunk as chunk

    rrd = tmp_path / "train.rrd"
    assert main(["train", "--product", "bracket", "--env", "cell", "--algorithm", "model-based", "--episodes", "2",
                 "--seeds", "1", "--jobs", "1", "--rrd", str(rrd), "--record-episodes"]) == 0
    capsys.readouterr()
    reader = chunk.RrdReader(str(rrd))
    episodes = sorted((row["sim_time"].total_seconds(), row["TextLog:text"][0])
                      for piece in reader.stream().to_chunks() if str(piece.entity_path) == "/episodes"
                      for row in piece.to_record_batch().to_pylist())
    assert [(at, text.split(":")[0]) for at, text in episodes] == [(0.0, "seed 0, episode 1"),
                                                                   (300.0, "seed 0, episode 2")]
    moved = {str(piece.entity_path) for piece in reader.stream().to_chunks()
             if str(piece.entity_path).startswith("/cell/") and "sim_time" in piece.timeline_names}
    assert "/cell/yumi_link_7_r" in moved  # the arm's poses over the episodes
    assert any(str(piece.entity_path).startswith("/seed_0/") for piece in reader.stream().to_chunks())  # the curves


def test_recording_episodes_needs_the_cell_and_a_recording(capsys) -> None:
    assert main(["train", "--algorithm", "model-based", "--episodes", "2", "--seeds", "1", "--record-episodes"]) == 2
    assert "--record-episodes: the 3-D of the episodes is the physics cell's" in capsys.readouterr().err
