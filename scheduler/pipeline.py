"""Several products through the cell at once (thesis chapter 8): the shortest schedule of N products
whose sub-actions share the sub-agents and the cell's fixtures, each product choosing its own way
through the workflow's alternatives and who does what.

It is an OR-Tools CP-SAT model over the workflow's graph of gstates (the rules of `twin/events.py`:
a panel needs the gstates it is reached from, a robot's selected arms execute a sub-action together,
a sub-agent does one thing at a time), with each fixture a product holds (`cell/resources.py`) an
interval that no other product's hold of it may overlap (or, with several copies of a fixture, no
more than that many at once), nor any sub-action of another product that works at it. Durations are
the expected ones, in whole milliseconds (CP-SAT is an integer solver). The search runs on one worker with a deterministic time limit, so the same
inputs give the same schedule on any machine.
"""

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ortools.sat.python import cp_model

from cell.resources import ArmRules, FixtureHold
from twin.errors import YumiCellError
from twin.graph import WorkflowGraph
from twin.mdp import executor_groups, robot_arms

SCALE = 1000  # model time units per second
# The deterministic time (CP-SAT's unit; here one of it took 4-5 s of wall time) a search may take
# by default: three shakers are proven optimal within it, six are not.
DEFAULT_TIME_LIMIT = 10.0
# A periodic schedule's product spans at most this many times one product's optimum.
SPAN_FACTOR = 2
# A periodic schedule's takt is searched to this resolution (s).
TAKT_RESOLUTION = 0.05
# The resource (of `repeat_shift`, of `conflict`) that is the space between the arms.
ZONE = "the space between the arms"


@dataclass(frozen=True)
class PipelineEntry:
    """One sub-action of one product: who executes it (both arms of a bimanual one), from when to when."""

    product: int
    agents: tuple[str, ...]
    sub_action: str
    start: float
    end: float
    # The workflow's panel it executes and the gstate that panel completes (what waits for it).
    panel: str
    gstate: int


@dataclass(frozen=True)
class HeldFixture:
    """A product's hold of a fixture, from when to when."""

    product: int
    fixture: str
    start: float
    end: float


@dataclass(frozen=True)
class PipelineSchedule:
    """The schedule found: its entries and holds, its makespan and the proven lower bound on it
    (equal when the search proved it optimal; None for a schedule read from a file)."""

    products: int
    entries: tuple[PipelineEntry, ...]
    holds: tuple[HeldFixture, ...]
    makespan: float
    bound: float | None
    optimal: bool

    def takt(self, alone: float) -> float | None:
        """What each product after the first adds to the makespan, one product taking `alone` s
        (None for one product)."""
        return (self.makespan - alone) / (self.products - 1) if self.products > 1 else None

    def to_json(self) -> list[dict[str, Any]]:
        """One entry per sub-agent and sub-action (a bimanual sub-action: one per arm), by start."""
        return [{"product": e.product, "agent": agent, "sub_action": e.sub_action, "start": e.start, "end": e.end}
                for e in sorted(self.entries, key=lambda e: (e.start, e.product)) for agent in e.agents]

    def utilisation(self, agents: tuple[str, ...], fixtures: tuple[str, ...],
                    copies: dict[str, int] | None = None) -> dict[str, float]:
        """Each sub-agent's and fixture's busy share of the makespan (of its copies' together)."""
        busy = dict.fromkeys((*agents, *fixtures), 0.0)
        for entry in self.entries:
            for agent in entry.agents:
                busy[agent] += entry.end - entry.start
        for hold in self.holds:
            busy[hold.fixture] += (hold.end - hold.start) / (copies or {}).get(hold.fixture, 1)
        return {name: seconds / self.makespan if self.makespan > 0 else 0.0 for name, seconds in busy.items()}


def held_fixtures(entries: list[PipelineEntry], holds: tuple[FixtureHold, ...]) -> tuple[HeldFixture, ...]:
    """Each product's holds of the fixtures, from the entries that take and free them."""
    held = []
    for product in sorted({e.product for e in entries}):
        own = {e.sub_action: e for e in entries if e.product == product}
        finish = max(e.end for e in own.values())
        for hold in holds:
            freer = own.get(hold.freed_by)
            freed = finish if freer is None else (freer.end if hold.freed_at_end else freer.start)
            held.append(HeldFixture(product, hold.fixture, own[hold.taken_by].start, freed))
    return tuple(held)


def assign_copies(holds: tuple[HeldFixture, ...], copies: dict[str, int]) -> dict[tuple[int, str], int]:
    """Which copy (1, 2, ...) of each fixture each product's hold takes: in the order of the holds'
    starts, the lowest-numbered copy free by then (a schedule that keeps to the copies has one)."""
    assigned: dict[tuple[int, str], int] = {}
    free_at: dict[str, list[float]] = {}
    for hold in sorted(holds, key=lambda h: (h.start, h.product)):
        ends = free_at.setdefault(hold.fixture, [float("-inf")] * copies.get(hold.fixture, 1))
        copy = next((c for c, end in enumerate(ends) if end <= hold.start + 1e-6),
                    min(range(len(ends)), key=ends.__getitem__))
        ends[copy] = hold.end
        assigned[hold.product, hold.fixture] = copy + 1
    return assigned


def conflict(schedule: PipelineSchedule, holds: tuple[FixtureHold, ...], rules: ArmRules,
             copies: dict[str, int]) -> str | None:
    """What a schedule of several products does that the cell cannot (a sub-agent at two things at
    once, a fixture held by more products than it has copies, two sub-actions between the arms at
    once, work at a warehouse another product holds, a loose piece set before a robot's move of
    what it rests on), or None."""
    for loose, mover in rules.loose_after:
        for e in schedule.entries:
            moved = next((m for m in schedule.entries if m.product == e.product and m.sub_action == mover), None)
            if (e.sub_action == loose and moved is not None and set(moved.agents) <= rules.arms
                    and e.start < moved.end - 1e-6):
                return (f"product {e.product} {e.sub_action} at {e.start:g} s comes before the end of its "
                        f"{' + '.join(moved.agents)} {mover} at {moved.end:g} s, which moves what it sets a piece on")
    uses: dict[str, list[tuple[float, float, str]]] = {}

    def use(resource: str, start: float, end: float, what: str) -> None:
        uses.setdefault(resource, []).append((start, end, what))

    for e in schedule.entries:
        what = f"product {e.product} {' + '.join(e.agents)} {e.sub_action} at {e.start:g} s"
        for agent in e.agents:
            use(agent, e.start, e.end, what)
        if any((e.sub_action, agent) in rules.zone for agent in e.agents):
            use(ZONE, e.start, e.end, what)
    for h in schedule.holds:
        use(h.fixture, h.start, h.end, f"product {h.product}'s hold of {h.fixture} from {h.start:g} s")
        for hold in holds:
            if hold.fixture == h.fixture:
                for e in schedule.entries:
                    if e.product != h.product and e.sub_action in hold.worked_by and e.start < h.end - 1e-6 \
                            and h.start < e.end - 1e-6:
                        return (f"product {e.product} {e.sub_action} at {e.start:g} s works at {h.fixture} while "
                                f"product {h.product} holds it")
    for resource, spans in uses.items():
        ends: list[tuple[float, str]] = []
        for start, end, what in sorted(spans):
            ends = [(e, w) for e, w in ends if e > start + 1e-6] + [(end, what)]
            if len(ends) > copies.get(resource, 1):
                return f"{what} overlaps {ends[0][1]} on {resource}"
    return None


class ProductModel:
    """One product's variables in a CP-SAT model: the route it takes, when each sub-action runs and
    each fixture hold, per the rules of the module's docstring."""

    def __init__(self, model: cp_model.CpModel, graph: WorkflowGraph, means: dict[tuple[str, str], int],
                 agents: tuple[str, ...], holds: tuple[FixtureHold, ...], horizon: int, tag: str,
                 rules: ArmRules = ArmRules()) -> None:
        arms = robot_arms(agents)
        work = [g for g in graph.gstates if not g.is_object]
        reach = {g.id: model.new_bool_var(f"{tag}reach{g.id}") for g in work}
        self.end = {g.id: model.new_int_var(0, horizon, f"{tag}end{g.id}") for g in work}
        model.add(reach[graph.root] == 1)
        consumers: dict[int, list[cp_model.IntVar]] = {g.id: [] for g in graph.gstates}
        # (panel name, executor group, is-chosen literal, start var, length) of every option, and
        # (panel id, gstate) of each.
        self.options: list[tuple[str, tuple[str, ...], cp_model.IntVar, cp_model.IntVar, int]] = []
        self.panels: list[tuple[str, int]] = []
        self.intervals: dict[str, list[tuple[cp_model.IntVar, int, cp_model.IntVar]]] = {a: [] for a in agents}
        for g in work:
            panel_uses = []
            for panel in g.panels:
                use = model.new_bool_var(f"{tag}use{panel.id}")
                panel_uses.append(use)
                needs = g.panel_inputs[panel.id]
                for n in needs:
                    model.add_implication(use, reach[n])
                    consumers[n].append(use)
                if not needs:  # a leaf panel: fed by its branch's object
                    consumers[next(o.id for o in graph.gstates if o.is_object and g.id in o.outputs)].append(use)
                choices = []
                for group in executor_groups(panel, arms):
                    chosen = model.new_bool_var(f"{tag}by{panel.id}{group}")
                    choices.append(chosen)
                    length = max(means[(panel.name, agent)] for agent in group)
                    start = model.new_int_var(0, horizon, f"{tag}start{panel.id}{group}")
                    model.add(self.end[g.id] == start + length).only_enforce_if(chosen)
                    for n in needs:
                        model.add(start >= self.end[n]).only_enforce_if(chosen)
                    for agent in group:
                        self.intervals[agent].append((start, length, chosen))
                    self.options.append((panel.name, group, chosen, start, length))
                    self.panels.append((panel.id, g.id))
                model.add(sum(choices) == use)
            model.add(sum(panel_uses) == reach[g.id])
        for g in graph.gstates:
            if g.is_object:
                model.add(sum(consumers[g.id]) == 1)
            elif g.id != graph.root:
                model.add(sum(consumers[g.id]) == reach[g.id])
        self.finish = self.end[graph.root]
        # A loose piece set on another after a robot's move of that one (`loose_after_robot_moves`).
        for loose, mover in rules.loose_after:
            for name, _, chosen, start, _ in self.options:
                for other, group, moved, begin, length in self.options:
                    if name == loose and other == mover and set(group) <= set(arms):
                        model.add(start >= begin + length).only_enforce_if([chosen, moved])
        # The options whose arms work between the arms (`cell.resources.shared_zone_work`).
        self.in_zone = [(start, length, chosen) for name, group, chosen, start, length in self.options
                        if any((name, agent) in rules.zone for agent in group)]
        # Each fixture hold: from the start of the sub-action that takes it to the start (or end) of
        # the one that frees it, or to the product's finish.
        self.holds: list[tuple[str, cp_model.IntVar, cp_model.IntVar]] = []
        # Each hold's work at its fixture outside it: (start, length, is-chosen) of those options.
        self.work: list[list[tuple[cp_model.IntVar, int, cp_model.IntVar]]] = [
            [(start, length, chosen) for name, _, chosen, start, length in self.options if name in hold.worked_by]
            for hold in holds]
        for hold in holds:
            taken, freed = model.new_int_var(0, horizon, ""), model.new_int_var(0, horizon, "")
            for name, _, chosen, start, length in self.options:
                if name == hold.taken_by:
                    model.add(taken == start).only_enforce_if(chosen)
                if name == hold.freed_by:
                    model.add(freed == start + (length if hold.freed_at_end else 0)).only_enforce_if(chosen)
            if hold.freed_by is None:
                model.add(freed == self.finish)
            model.add(freed >= taken)
            self.holds.append((hold.fixture, taken, freed))

    def entries(self, solver: cp_model.CpSolver, product: int) -> list[PipelineEntry]:
        return [PipelineEntry(product, group, name, solver.value(start) / SCALE, (solver.value(start) + length) / SCALE,
                              panel, gstate)
                for (name, group, chosen, start, length), (panel, gstate) in zip(self.options, self.panels)
                if solver.boolean_value(chosen)]


def _scaled_means(means: dict[tuple[str, str], float]) -> dict[tuple[str, str], int]:
    return {key: round(mean * SCALE) for key, mean in means.items()}


def horizon_of(graph: WorkflowGraph, means: dict[tuple[str, str], int], products: int) -> int:
    """Every panel executed by its slowest sub-agent, one after the other: no schedule is longer."""
    one = sum(max(m for (name, _), m in means.items() if name == p.name) for g in graph.gstates for p in g.panels)
    return max(one * products, 1)


def _solver(time_limit: float) -> cp_model.CpSolver:
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1  # deterministic
    solver.parameters.random_seed = 0
    solver.parameters.max_deterministic_time = time_limit
    return solver


def _hold_interval(model: cp_model.CpModel, taken: cp_model.IntVar, freed: cp_model.IntVar,
                   least: int, horizon: int, shift: int = 0) -> cp_model.IntervalVar:
    length = model.new_int_var(least, horizon, "")
    model.add(length == freed - taken)
    return model.new_interval_var(taken + shift, length, freed + shift, "")


@dataclass(frozen=True)
class _Alone:
    """One product with the cell to itself: its optimal schedule, and (model units) each hold's
    shortest length over every schedule and the least time from the product's start to it and
    from its end to the product's finish. What every product needs whatever the others do lets the
    search of several products prove far better bounds than the precedences alone."""

    schedule: PipelineSchedule
    least_holds: list[int]
    least_before: list[int]
    least_after: list[int]

    @property
    def finish(self) -> int:
        return round(self.schedule.makespan * SCALE)

    def bound(self, products: int, copies: dict[str, int], holds: tuple[FixtureHold, ...]) -> int:
        """A lower bound on the makespan of `products`: one product's makespan, and through each
        fixture, the products' holds one after the other on each of its copies."""
        through = [before + -(-products // copies.get(hold.fixture, 1)) * least + after
                   for hold, least, before, after in zip(holds, self.least_holds, self.least_before, self.least_after)]
        return max([self.finish, *through])


def _schedule(solver: cp_model.CpSolver, status: int, built: list["ProductModel"], makespan: Any) -> PipelineSchedule:
    """The schedule a solved model of `built` products holds."""
    entries = [e for k, product in enumerate(built, start=1) for e in product.entries(solver, k)]
    held = [HeldFixture(k, name, solver.value(taken) / SCALE, solver.value(freed) / SCALE)
            for k, product in enumerate(built, start=1) for name, taken, freed in product.holds]
    return PipelineSchedule(len(built), tuple(entries), tuple(held), solver.value(makespan) / SCALE,
                            solver.best_objective_bound / SCALE, status == cp_model.OPTIMAL)


def _alone(graph: WorkflowGraph, means: dict[tuple[str, str], int], agents: tuple[str, ...],
           holds: tuple[FixtureHold, ...], rules: ArmRules, time_limit: float) -> _Alone:
    horizon = horizon_of(graph, means, 1)

    def solved(objective: Callable[[ProductModel], Any]) -> tuple[cp_model.CpSolver, ProductModel, int]:
        model = cp_model.CpModel()
        product = ProductModel(model, graph, means, agents, holds, horizon, "", rules)
        one_thing_at_a_time(model, agents, [product])
        model.minimize(objective(product))
        solver = _solver(time_limit)
        return solver, product, solver.solve(model)

    solver, product, status = solved(lambda p: p.finish)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise YumiCellError(f"no schedule of one product found within the time limit of {time_limit:g}")

    def least(objective: Callable[[ProductModel], Any]) -> int:
        return int(solved(objective)[0].best_objective_bound)

    return _Alone(_schedule(solver, status, [product], product.finish),
                  [least(lambda p, k=k: p.holds[k][2] - p.holds[k][1]) for k in range(len(holds))],
                  [least(lambda p, k=k: p.holds[k][1]) for k in range(len(holds))],
                  [least(lambda p, k=k: p.finish - p.holds[k][2]) for k in range(len(holds))])


# A product in a model and how far (model units) its times are shifted there: products of their
# own (0), or one product's copies each a takt later (a periodic schedule).
Unit = tuple[ProductModel, int]


def _optional(model: cp_model.CpModel, options: list[tuple[cp_model.IntVar, int, cp_model.IntVar]],
              shift: int = 0) -> list[cp_model.IntervalVar]:
    return [model.new_optional_interval_var(start + shift, length, start + shift + length, chosen, "")
            for start, length, chosen in options]


def one_thing_at_a_time(model: cp_model.CpModel, agents: tuple[str, ...], products: list[ProductModel]) -> None:
    """Each sub-agent does one sub-action at a time, of whichever product; and one arm's (or one
    bimanual) sub-action at a time works between the arms."""
    _one_thing_at_a_time(model, agents, [(product, 0) for product in products])


def _one_thing_at_a_time(model: cp_model.CpModel, agents: tuple[str, ...], units: list[Unit]) -> None:
    for agent in agents:
        model.add_no_overlap([i for product, shift in units for i in _optional(model, product.intervals[agent], shift)])
    model.add_no_overlap([i for product, shift in units for i in _optional(model, product.in_zone, shift)])


def _share_fixtures(model: cp_model.CpModel, holds: tuple[FixtureHold, ...], fixture_copies: dict[str, int],
                    units: list[Unit], least_holds: list[int], horizon: int) -> None:
    """Each fixture held by no more products at once than it has copies, and none working at one
    (a warehouse) that another holds."""
    intervals = [[_hold_interval(model, taken, freed, least, horizon, shift)
                  for (_, taken, freed), least in zip(product.holds, least_holds)] for product, shift in units]
    for h, hold in enumerate(holds):
        copies = fixture_copies.get(hold.fixture, 1)
        _no_overlap(model, [own[h] for own in intervals], copies)
        for (k, _), (_, (other, shift)) in itertools.permutations(enumerate(units), 2):
            for work in _optional(model, other.work[h] if copies == 1 else [], shift):
                model.add_no_overlap([intervals[k][h], work])


def repeat_shift(intervals: dict[str, list[tuple[int, int]]], capacity: dict[str, int], products: int,
                 longest: int) -> int:
    """The least shift d such that `products` copies of one schedule, copy k shifted by k·d, use no
    resource more than its capacity at once (`intervals`: each resource's (start, end) in the one
    schedule; d = `longest`, the schedule's end, always does)."""

    def fits(shift: int) -> bool:
        for resource, spans in intervals.items():
            events = sorted((start + k * shift, end + k * shift) for k in range(products) for start, end in spans)
            ends: list[int] = []
            for start, end in events:
                ends = [e for e in ends if e > start] + [end]
                if len(ends) > capacity.get(resource, 1):
                    return False
        return True

    # The least shift that fits is one where some copy's interval just meets another's.
    candidates = {longest} | {-(-(end - start) // m) for spans in intervals.values() for _, end in spans
                              for start, _ in spans for m in range(1, products) if end > start}
    return next(d for d in sorted(c for c in candidates if 0 < c <= longest) if fits(d))


def _no_overlap(model: cp_model.CpModel, intervals: list[cp_model.IntervalVar], capacity: int) -> None:
    if capacity == 1:
        model.add_no_overlap(intervals)
    else:
        model.add_cumulative(intervals, [1] * len(intervals), capacity)


def _used(alone: PipelineSchedule, agents: tuple[str, ...], rules: ArmRules
          ) -> dict[str, list[tuple[int, int]]]:
    """When one product's schedule uses each sub-agent, fixture and the space between the arms
    (model units), for `repeat_shift`."""
    used: dict[str, list[tuple[int, int]]] = {agent: [] for agent in agents}
    for entry in alone.entries:
        span = (round(entry.start * SCALE), round(entry.end * SCALE))
        for agent in entry.agents:
            used[agent].append(span)
        if any((entry.sub_action, agent) in rules.zone for agent in entry.agents):
            used.setdefault(ZONE, []).append(span)
    for hold in alone.holds:
        used.setdefault(hold.fixture, []).append((round(hold.start * SCALE), round(hold.end * SCALE)))
    return used


def _hint(model: cp_model.CpModel, product: ProductModel, alone: PipelineSchedule, shift: int) -> None:
    """Start the search from one product's schedule, `shift` later."""
    starts = {(e.panel, e.agents): round(e.start * SCALE) for e in alone.entries}
    for (_, group, chosen, start, _), (panel, _) in zip(product.options, product.panels):
        model.add_hint(chosen, (panel, group) in starts)
        if (panel, group) in starts:
            model.add_hint(start, starts[panel, group] + shift)


def pipeline_schedule(graph: WorkflowGraph, means: dict[tuple[str, str], float], agents: tuple[str, ...],
                      holds: tuple[FixtureHold, ...], products: int, fixture_copies: dict[str, int],
                      time_limit: float = DEFAULT_TIME_LIMIT, rules: ArmRules = ArmRules()
                      ) -> tuple[PipelineSchedule, PipelineSchedule]:
    """The shortest schedule of `products` products (makespan: the last one finished) that the
    search finds within `time_limit`, with the bound it proved; and one product's alone (the
    search's start and bounds: what the products at once are compared with). `rules`: how the arms' work is
    kept apart (`cell.resources.ArmRules`)."""
    scaled = _scaled_means(means)
    alone = _alone(graph, scaled, agents, holds, rules, time_limit)
    model = cp_model.CpModel()
    horizon = horizon_of(graph, scaled, products)
    built = [ProductModel(model, graph, scaled, agents, holds, horizon, f"p{k}_", rules) for k in range(products)]
    # The search starts from one product's optimum repeated, each copy as soon as it fits.
    shift = repeat_shift(_used(alone.schedule, agents, rules), fixture_copies, products, alone.finish)
    for k, product in enumerate(built):
        model.add(product.finish >= alone.finish)
        _hint(model, product, alone.schedule, k * shift)
    one_thing_at_a_time(model, agents, built)
    _share_fixtures(model, holds, fixture_copies, [(product, 0) for product in built], alone.least_holds, horizon)
    # Products are alike: numbered in the order they are finished (a symmetry the search need not explore).
    for earlier, later in zip(built, built[1:]):
        model.add(earlier.finish <= later.finish)
    makespan = model.new_int_var(alone.bound(products, fixture_copies, holds), horizon, "makespan")
    model.add_max_equality(makespan, [p.finish for p in built])
    model.minimize(makespan)
    solver = _solver(time_limit)
    status = solver.solve(model)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise YumiCellError(f"no schedule of {products} products found within the time limit of {time_limit:g} "
                            f"(CP-SAT: {solver.status_name(status)}): give a longer --time-limit")
    return _schedule(solver, status, built, makespan), alone.schedule


@dataclass(frozen=True)
class PeriodicSchedule:
    """The steady state of a long run: one product's schedule that the next product repeats `takt`
    s later, and the next after it as much again (its sub-actions overlap those of the products
    before and after it); `bound`: a takt proven too short (or the busiest sub-agent's load)."""

    takt: float
    bound: float
    optimal: bool
    entries: tuple[PipelineEntry, ...]
    span: float  # from the product's first start to its finish

    @property
    def throughput_per_hour(self) -> float:
        return 3600.0 / self.takt


def periodic_schedule(graph: WorkflowGraph, means: dict[tuple[str, str], float], agents: tuple[str, ...],
                      holds: tuple[FixtureHold, ...], fixture_copies: dict[str, int],
                      rules: ArmRules, alone: PipelineSchedule,
                      time_limit: float = DEFAULT_TIME_LIMIT) -> PeriodicSchedule:
    """The shortest takt, to TAKT_RESOLUTION, of products started one takt apart, each as every other
    (a periodic, or cyclic, schedule: what a long run settles into). A bisection between the
    busiest sub-agent's load and one product's optimum repeated as soon as it fits: each takt tried
    is a CP-SAT search (within `time_limit`) for one product whose copies that can overlap its span,
    each a takt after the one before, share the sub-agents, the fixtures and the space between the
    arms as several products do; among that takt's schedules, the shortest span. A takt the search
    neither finds nor proves impossible ends the bisection there (`optimal` False).
    `alone`: one product's optimum."""
    scaled = _scaled_means(means)
    finish = round(alone.makespan * SCALE)
    low = _least_load(graph, scaled, agents, holds, rules, time_limit) - 1  # too short: below the load
    high = repeat_shift(_used(alone, agents, rules), fixture_copies, -(-SPAN_FACTOR * finish // max(low, 1)) + 1,
                        finish)
    best = _periodic(graph, scaled, agents, holds, fixture_copies, rules, alone, high, time_limit)
    if best is None:
        raise YumiCellError(f"no periodic schedule found within the time limit of {time_limit:g}: give a longer "
                            "--time-limit")
    proven = True
    while high - low > TAKT_RESOLUTION * SCALE:
        takt = (low + high) // 2
        found = _periodic(graph, scaled, agents, holds, fixture_copies, rules, alone, takt, time_limit)
        if found is False:
            low = takt
        elif found is None:
            proven = False
            break
        else:
            high, best = takt, found
    entries, span = best
    return PeriodicSchedule(high / SCALE, (low + 1) / SCALE, proven, entries, span)


def _periodic(graph: WorkflowGraph, means: dict[tuple[str, str], int], agents: tuple[str, ...],
              holds: tuple[FixtureHold, ...], fixture_copies: dict[str, int], rules: ArmRules,
              alone: PipelineSchedule, takt: int, time_limit: float
              ) -> tuple[tuple[PipelineEntry, ...], float] | bool | None:
    """One product's schedule (and span) repeated every `takt` (model units); False where none
    is, None where the search found none within `time_limit` nor proved there is none."""
    finish = round(alone.makespan * SCALE)
    model = cp_model.CpModel()
    product = ProductModel(model, graph, means, agents, holds, SPAN_FACTOR * finish, "", rules)
    # A product's span is looked at up to SPAN_FACTOR times one product's optimum: the copies that
    # can overlap it are those started within that.
    model.add(product.finish <= SPAN_FACTOR * finish)
    units = [(product, k * takt) for k in range(-(-SPAN_FACTOR * finish // takt) + 1)]
    _one_thing_at_a_time(model, agents, units)
    _share_fixtures(model, holds, fixture_copies, units, [0] * len(holds), SPAN_FACTOR * finish)
    model.minimize(product.finish)
    _hint(model, product, alone, 0)
    solver = _solver(time_limit)
    status = solver.solve(model)
    if status == cp_model.INFEASIBLE:
        return False
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None
    return tuple(product.entries(solver, 1)), solver.value(product.finish) / SCALE


def _least_load(graph: WorkflowGraph, means: dict[tuple[str, str], int], agents: tuple[str, ...],
                holds: tuple[FixtureHold, ...], rules: ArmRules, time_limit: float) -> int:
    """The least, over one product's ways through the workflow, of its busiest sub-agent's time
    (model units): no takt is shorter."""
    model = cp_model.CpModel()
    product = ProductModel(model, graph, means, agents, holds, horizon_of(graph, means, 1), "", rules)
    busiest = model.new_int_var(0, horizon_of(graph, means, 1), "busiest")
    for agent in agents:
        model.add(busiest >= sum(length * chosen for _, length, chosen in product.intervals[agent]))
    model.add(busiest >= sum(length * chosen for _, length, chosen in product.in_zone))
    model.minimize(busiest)
    solver = _solver(time_limit)
    solver.solve(model)
    return int(solver.best_objective_bound)
