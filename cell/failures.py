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
