"""The planner's one exception type for bad input and impossible plans."""


class PlanningError(ValueError):
    """Bad planner input or a plan that cannot be made; the message is one line a user can act on."""
