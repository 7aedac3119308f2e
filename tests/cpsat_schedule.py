"""An independent model of the event-driven schedule, in OR-Tools CP-SAT: the check of the search in
twin/events.py. It shares only the graph of gstates with it, and states the rules as constraints:

- each gstate on the chosen route is completed by exactly one of its panels, a panel needs every
  gstate it is reached from, and every completed gstate but the last feeds exactly one panel (each
  object: one leaf panel), so the chosen panels form one way through the alternatives;
- a used panel is executed by one executor group (a robot's selected arms together, or one other
  sub-agent), for as long as the longest of the group's durations;
- it starts after the gstates it needs are completed; a sub-agent does one thing at a time.

Durations are integers in units of 1/`scale` s (CP-SAT is an integer solver).
"""

from ortools.sat.python import cp_model

from twin.graph import WorkflowGraph


def _groups(selected: tuple[str, ...], agents: tuple[str, ...]) -> list[tuple[str, ...]]:
    """The two arms of one robot (`<robot>R` and `<robot>L`, both in the workflow) go together."""
    arms = [a for a in selected if a[-1:] in "RL" and a[:-1] + ("L" if a[-1] == "R" else "R") in agents]
    robots: dict[str, list[str]] = {}
    for arm in arms:
        robots.setdefault(arm[:-1], []).append(arm)
    return [tuple(group) for group in robots.values()] + [(a,) for a in selected if a not in arms]


def cpsat_optimum(graph: WorkflowGraph, means: dict[tuple[str, str], float], scale: int) -> float:
    """The shortest cycle time (s) of the workflow when every sub-agent starts as soon as it can."""
    model = cp_model.CpModel()
    agents = graph.workflow.sub_agents
    horizon = sum(round(max(m for (name, _), m in means.items() if name == p.name) * scale)
                  for g in graph.gstates for p in g.panels)
    work = [g for g in graph.gstates if not g.is_object]
    reach = {g.id: model.NewBoolVar(f"reach{g.id}") for g in work}
    end = {g.id: model.NewIntVar(0, horizon, f"end{g.id}") for g in work}
    model.Add(reach[graph.root] == 1)
    used: dict[tuple[int, str], cp_model.IntVar] = {}
    consumers: dict[int, list[cp_model.IntVar]] = {g.id: [] for g in graph.gstates}
    per_agent: dict[str, list[cp_model.IntervalVar]] = {a: [] for a in agents}
    for g in work:
        for panel in g.panels:
            use = used[g.id, panel.id] = model.NewBoolVar(f"use{panel.id}")
            needs = g.panel_inputs[panel.id]
            if needs:
                for n in needs:
                    model.AddImplication(use, reach[n])
                    consumers[n].append(use)
            else:  # a leaf panel: fed by its branch's object
                source = next(o.id for o in graph.gstates if o.is_object and g.id in o.outputs)
                consumers[source].append(use)
            choices = []
            for group in _groups(panel.selected, agents):
                by = model.NewBoolVar(f"by{panel.id}{group}")
                choices.append(by)
                length = max(round(means[(panel.name, a)] * scale) for a in group)
                start = model.NewIntVar(0, horizon, "")
                interval = model.NewOptionalIntervalVar(start, length, start + length, by, "")
                model.Add(end[g.id] == start + length).OnlyEnforceIf(by)
                for n in needs:
                    model.Add(start >= end[n]).OnlyEnforceIf(by)
                for agent in group:
                    per_agent[agent].append(interval)
            model.Add(sum(choices) == use)
        model.Add(sum(used[g.id, p.id] for p in g.panels) == reach[g.id])
    for g in graph.gstates:
        if g.is_object:
            model.Add(sum(consumers[g.id]) == 1)
        elif g.id != graph.root:
            model.Add(sum(consumers[g.id]) == reach[g.id])
    for intervals in per_agent.values():
        model.AddNoOverlap(intervals)
    model.Minimize(end[graph.root])
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1  # deterministic, and CI has 2 cores
    solver.parameters.max_time_in_seconds = 60.0
    status = solver.Solve(model)
    assert status == cp_model.OPTIMAL, solver.StatusName(status)
    return solver.ObjectiveValue() / scale
