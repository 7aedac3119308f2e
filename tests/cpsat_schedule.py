"""The event-driven optimum as a CP-SAT model: the check of the search in twin/events.py. It is one
product of the model of several (`scheduler/pipeline.py`), which states the rules as constraints
where the search explores states; they share only the graph of gstates and the grouping of a
robot's arms (`twin.mdp.executor_groups`):

- each gstate on the chosen route is completed by exactly one of its panels, a panel needs every
  gstate it is reached from, and every completed gstate but the last feeds exactly one panel (each
  object: one leaf panel), so the chosen panels form one way through the alternatives;
- a used panel is executed by one executor group (a robot's selected arms together, or one other
  sub-agent), for as long as the longest of the group's durations;
- it starts after the gstates it needs are completed; a sub-agent does one thing at a time.

Durations are integers in units of 1/`scale` s (CP-SAT is an integer solver).
"""

from ortools.sat.python import cp_model

from scheduler.pipeline import ProductModel, horizon_of, one_thing_at_a_time
from twin.graph import WorkflowGraph


def cpsat_optimum(graph: WorkflowGraph, means: dict[tuple[str, str], float], scale: int) -> float:
    """The shortest cycle time (s) of the workflow when every sub-agent starts as soon as it can."""
    scaled = {key: round(mean * scale) for key, mean in means.items()}
    agents = graph.workflow.sub_agents
    model = cp_model.CpModel()
    product = ProductModel(model, graph, scaled, agents, (), horizon_of(graph, scaled, 1), "")
    one_thing_at_a_time(model, agents, [product])
    model.minimize(product.finish)
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1  # deterministic, and CI has 2 cores
    solver.parameters.max_time_in_seconds = 60.0
    status = solver.solve(model)
    assert status == cp_model.OPTIMAL, solver.status_name(status)
    return solver.objective_value / scale
