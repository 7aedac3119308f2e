"""Small workflows for the scheduler tests: a drawing compiled by the twin, and a durations table
for every (sub-action, sub-agent) its MDP uses."""

from pathlib import Path

from twin.drawing import LayeredShape, drawio_file
from twin.durations import RewardModel, read_durations, reward_model
from twin.mdp import AssemblyMDP, compile_workflow


def compile_shape(shape: LayeredShape, folder: Path) -> AssemblyMDP:
    path = folder / "workflow.drawio"
    path.write_text(drawio_file(shape.spec()), encoding="utf-8")
    return compile_workflow(path)


def durations_for(mdp: AssemblyMDP, folder: Path, mean_of, var: float) -> RewardModel:
    """Write a TOML with mean `mean_of(sub_action, agent)` and variance `var` for every entry."""
    entries: dict[str, dict[str, float]] = {}
    for row in mdp.action_table:
        for index, agent in zip(row, mdp.sub_agents):
            if index:
                name = mdp.sub_actions[index]
                entries.setdefault(name, {})[agent] = mean_of(name, agent)
    lines = []
    for name, agents in entries.items():
        lines.append(f"[{name}]")
        lines += [f"{agent} = {{ mean = {mean!r}, var = {var!r} }}" for agent, mean in agents.items()]
    path = folder / "durations.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return reward_model(mdp, read_durations(path))


# Two independent branches (one with two alternative panels), a join and a tail, for a robot's
# two arms and one human: a few dozen state-action pairs.
SMALL_SHAPE = LayeredShape(
    sub_agents=("RobR", "RobL", "Op"), layers=((1, 2), (1,)), tail=1,
    selections=(frozenset({"RobR", "Op"}), frozenset({"RobL"}), frozenset({"Op"}),
                frozenset({"RobL", "Op"}), frozenset({"Op", "RobR"}), frozenset({"RobR", "RobL"})))
