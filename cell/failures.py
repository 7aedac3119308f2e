"""Why a skill fails: the one exception that the planner, the controllers and the primitives of an
arm raise (re-exported by `cell.skills`). Its own module so that the planner and the controllers,
below `cell.skills`, raise it without importing the primitives that use them."""

CAUSES = ("ik", "missing piece", "grasp missed", "dropped", "collision", "force never reached",
          "not attached", "thread not engaged", "timeout", "joint limit", "instability", "misplaced",
          "setup")


class SkillFailure(Exception):
    """A primitive that did not achieve its result; `cause` is one of CAUSES."""

    def __init__(self, cause: str, detail: str) -> None:
        assert cause in CAUSES, cause
        super().__init__(f"{cause}: {detail}")
        self.cause, self.detail = cause, detail


class ArmInTheWay(SkillFailure):
    """A move every route of which hit something, among them what moves on (the other arm, a piece a
    human carries): one that may clear once it has (the skill waits for it, as an interlock would)."""

    def __init__(self, detail: str) -> None:
        super().__init__("collision", detail)


class GiveWay(ArmInTheWay):
    """Both arms wait for each other to move on, and this one waited last: it gives way (goes home and
    starts its step again, where it has changed nothing that the step depends on)."""
