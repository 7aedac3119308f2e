"""The sub-agents of a workflow as the cell knows them, by the one rule the twin uses too
(`twin.mdp.robot_arms`): `<robot>R` and `<robot>L` are the two arms of one robot, and every other
sub-agent is a human. The cell's robot is named in the cell file; its right arm is `<name>R`, its
left arm `<name>L`. A human works kinematically, with a hand of its own (cell/human.py)."""

from dataclasses import dataclass

from twin.errors import InputFileError
from twin.mdp import robot_arms

SIDES = {"R": "right", "L": "left"}
# Who builds the WIP a calibration run starts from: the human kinematically, or the robots in physics
# where the workflow lets them (cell/calibration.py).
BUILDERS = ("human", "robot")


@dataclass(frozen=True)
class CellAgents:
    """Which sub-agents of a workflow are the robot's arms (by side) and which are humans."""

    arms: dict[str, str]
    humans: tuple[str, ...]

    def side(self, agent: str) -> str | None:
        """The arm's side, or None for a human."""
        return self.arms.get(agent)

    @property
    def setup_agent(self) -> str:
        """Who builds a calibration run's WIP kinematically: the first human (a workflow without one
        still has the cell's kinematic hand, under the name of the robot's setup)."""
        return self.humans[0] if self.humans else SETUP_HAND

    @property
    def hands(self) -> int:
        """Human hands the scene needs: one per human, and one for setups where there is none."""
        return max(len(self.humans), 1)

    def hand_index(self, agent: str) -> int:
        """The hand (1, 2, ...) of a human sub-agent."""
        return self.humans.index(agent) + 1 if agent in self.humans else 1


# The name under which the kinematic hand builds setups where the workflow has no human.
SETUP_HAND = "setup hand"


def cell_agents(sub_agents: tuple[str, ...], robot: str, source: object) -> CellAgents:
    """The cell's view of a workflow's sub-agents; a workflow whose arms are another robot's is
    refused, naming the file (`source`)."""
    arms_of = robot_arms(sub_agents)
    for other in sorted(set(arms_of.values()) - {robot}):
        raise InputFileError(source, f"{other}R and {other}L are the arms of a robot '{other}', but this cell's robot "
                                     f"is '{robot}' (its arms are {robot}R and {robot}L: the cell file's robot.name)",
                             "sub-agents")
    return CellAgents({agent: SIDES[agent[-1]] for agent in arms_of},
                      tuple(agent for agent in sub_agents if agent not in arms_of))


def robot_agents(robot: str) -> tuple[str, str]:
    """The sub-agent names of the cell's right and left arms."""
    return f"{robot}R", f"{robot}L"
