"""Thesis §7 on the twin, with both estimators of the human side by side (issue 20): the thesis'
FIFO memories and the shared-factor model with its change detector (scheduler/human_model.py),
every technique and memory, against a human who tires as a step (figure 7.2's analogue in
docs/adapt.png), who tires gradually, and who recovers after a break; and a steady human over 100
products for the detector's false alarms. Writes its section of docs/results.md (between its
markers; the rest of the file is left as it is) and docs/adapt.png.

    PYTHONPATH=. python scripts/adapt_study.py [--tests 10] [--jobs 2] [--out docs/results.md]
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from scheduler.adapt_command import DEFAULT_FATIGUE, DEFAULT_MEMORIES, figure_png, label  # noqa: E402
from scheduler.adaptation import (DEFAULT_PROBE_HORIZON, TechniqueSummary, adapt, summarise,  # noqa: E402
                                  tiring_human)
from scheduler.human_model import CORRECTION_PRIOR_STD, CUSUM_SHIFT, CUSUM_THRESHOLD, ESTIMATORS  # noqa: E402
from twin.atomic import atomic_outputs, validate_output  # noqa: E402
from twin.durations import read_durations  # noqa: E402
from twin.mdp import compile_workflow  # noqa: E402
from _sections import write_section  # noqa: E402  (this folder's)

SHAKER = ROOT / "assets/products/shaker/workflow.drawio"
DURATIONS = ROOT / "assets/products/shaker/reference.toml"
FIGURE = ROOT / "docs/adapt.png"
# §7's test: 20 products, the human tired after the 4th, a 0.3 s tolerance.
PRODUCTS, AFTER, TOLERANCE = 20, 4, 0.3
LEARNERS = ["q-learning", "delayed-q"]
TECHNIQUES = [*LEARNERS, "policy-iteration"]
LONG_PRODUCTS = 40  # policy iteration on the memories, run for longer
SETTLED = 8  # P(reference) is averaged from this product on (the products 8-20)
CHANGE_SPAN = 8  # drift: products to reach the factor; recovery: products tired
OTHER_MEMORY = 10  # the drift and the recovery: one memory
STEADY_PRODUCTS = 100  # a human who never tires: the detector's false alarms


def back_at(summary: TechniqueSummary, start: int, end: int) -> str:
    """The first product from `start` (1-based) from which the mean stays within the tolerance up to
    `end`, or never."""
    for product in range(start, end + 1):
        if all(summary.within_tolerance[p - 1] for p in range(product, end + 1)):
            return str(product)
    return "never"


def _per_product(reference: list[float], summaries: list[TechniqueSummary]) -> list[str]:
    names = [label(s) for s in summaries]
    lines = ["| product | reference [s] | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for index, cycle in enumerate(reference):
        cells = [f"{s.mean_cycle_times[index]:.2f} ({s.p_reference[index]:.1f}){' ✓' if s.within_tolerance[index] else ''}"
                 for s in summaries]
        lines.append(f"| {index + 1} | {cycle:.2f} | " + " | ".join(cells) + " |")
    return lines


def _span(values: list[float]) -> str:
    return f"{min(values):.2f}" if min(values) == max(values) else f"{min(values):.2f}–{max(values):.2f}"


def _findings(summaries: list[TechniqueSummary]) -> list[str]:
    """What the second table shows, from its numbers."""
    def first(s: TechniqueSummary) -> float:
        within = [p + 1 for p in range(AFTER, len(s.within_tolerance)) if s.within_tolerance[p]]
        return within[0] if within else float("inf")

    def settled(s: TechniqueSummary) -> float:
        return float(np.mean(s.p_reference[SETTLED - 1:PRODUCTS]))

    by = {name: [s for s in summaries if s.estimator == name] for name in ESTIMATORS}
    shared, fifo = by["shared-factor"], by["fifo"]
    latest = max(first(s) for s in shared)
    dq = [s for s in shared if s.technique == "delayed-q"]
    others = [s for s in shared if s.technique != "delayed-q"]
    fifo_first = [first(s) for s in fifo]
    return [
        f"- With the shared factor every technique at every memory is within 0.3 s of the reference by product "
        f"{latest:g} at the latest (FIFO: {min(fifo_first):g}" + (" to never" if max(fifo_first) == float("inf")
                                                                   else f" to {max(fifo_first):g}") + "), and "
        f"P(reference) over products {SETTLED}–{PRODUCTS} is {_span([settled(s) for s in others])} for Q-learning "
        f"and policy iteration (FIFO: {_span([settled(s) for s in fifo if s.technique != 'delayed-q'])}). FIFO "
        "lags because a human sub-action that the schedule in use does not give the human is never measured, so "
        "its memory keeps the fresh worker's mean, and the tired reference needs exactly such sub-actions; the "
        "shared factor carries what the measured ones show to them.",
        f"- Delayed Q-learning reaches P(reference) {_span([settled(s) for s in dq])} over products "
        f"{SETTLED}–{PRODUCTS} with the shared factor: as high as its convergence allows, which before the step, "
        f"on the fresh human's own table, is P(reference) {_span([float(np.mean(s.p_reference[:AFTER])) for s in dq])} "
        "(2000 episodes do not bring every seed to the optimum: tables 5.4–5.5).",
        f"- The detector fires {_span([s.alarms_per_test for s in shared])} times per test (the step), and "
        f"{_span([float(sum(s.probing)) for s in shared])} products per test measure a sub-action on purpose: "
        "those the change left unknown, while the optimum is near enough to giving them to the human.",
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    args = parser.parse_args()
    validate_output(str(args.out), [SHAKER, DURATIONS], "--out")
    mdp, table = compile_workflow(SHAKER), read_durations(DURATIONS)
    estimators, memories = list(ESTIMATORS), list(DEFAULT_MEMORIES)

    def run(techniques: list[str], memory: list[int], products: int, change: str = "step",
            factor: float = DEFAULT_FATIGUE) -> tuple[list[float], list[TechniqueSummary], float]:
        print(f"adapt_study: {' '.join(techniques)}, {change} x{factor:g}, {products} products", file=sys.stderr)
        human = tiring_human(mdp, table, AFTER, factor, change, CHANGE_SPAN)
        reference, runs = adapt(mdp, human, techniques, estimators, memory, products, args.tests, None, 0, args.jobs)
        return reference, summarise(runs, reference, TOLERANCE), max(max(r.learning_seconds) for r in runs)

    reference, step, longest = run(LEARNERS, memories, PRODUCTS)
    long_reference, long_step, _ = run(["policy-iteration"], memories, LONG_PRODUCTS)
    with atomic_outputs([FIGURE], [SHAKER, DURATIONS]) as (figure,):
        figure.write_bytes(figure_png(reference, step, TOLERANCE, AFTER))
    shown = [s for s in step if s.memory == OTHER_MEMORY]
    lines = [
        "", f"## §7: dynamic assignment with a tiring human (figure 7.2; every human mean ×{DEFAULT_FATIGUE:g} "
        f"after product {AFTER})", "",
        f"`yumi-cell adapt --durations {DURATIONS.relative_to(ROOT)} --estimator fifo shared-factor`: after every "
        "product the twin's human durations become what an estimator makes of the human's measured durations, and "
        "the schedule is learned again on the twin, from scratch (Q-learning B-C with averaged reward, 1000 "
        "episodes; Delayed Q-learning m = 1, ε1 = 1, 2000 episodes; or policy iteration); the reference is policy "
        "iteration on the true durations. The estimators (`scheduler/human_model.py`):",
        "- **fifo**, the thesis': per human sub-action the mean of its last L durations, filled at first with L "
        "copies of the table's mean.",
        "- **shared-factor**: a worker who tires is slower at everything at once, so a duration is f · c_i · μ_i "
        "(μ_i the fresh mean, f a factor shared by the human's sub-actions, c_i a correction of sub-action i near 1). "
        "Each measurement is kept as its ratio to μ_i in the same L-long memories; f is their mean over all the "
        "sub-actions, so one the schedule has not given the human lately follows the others; c_i is Bayesian, a "
        f"prior N(1, {CORRECTION_PRIOR_STD:g}²) and the sub-action's own ratios. A two-sided CUSUM on the "
        f"standardised residuals (k = {CUSUM_SHIFT / 2:g}, tuned to a shift of {CUSUM_SHIFT:g} standard deviations; "
        f"h = {CUSUM_THRESHOLD:g}) is the change detector: chosen because the change sought is a shift in a mean "
        "at an unknown time, for which it is the classical test, with a false-alarm rate that can be set (about one "
        "in 10^5 steady measurements) and a delay of about 3 measurements for the step here (3 standard deviations "
        "or more). On an alarm every memory forgets what it held before the estimated change point, so f is the "
        "mean of what was measured since: the estimates follow the step at once, and a steady human, who raises no "
        "alarm, keeps them as calm as FIFO's.",
        "- **Measuring on purpose** (shared-factor): a human sub-action whose memory is not full (it forgot at a "
        "change) is given to the human when the expected gain is worth the expected cost: where the optimum would "
        "change if it were one standard deviation of its estimate faster, the saving per product then, times that "
        f"case's probability (16 %), times the {DEFAULT_PROBE_HORIZON} products a measurement serves "
        "(`--probe-horizon`), against what the schedule that measures it loses now at the estimates.", "",
        f"A cell: the mean over {args.tests} tests of the true expected cycle time of the schedule used for that "
        "product, P(reference) in brackets (the fraction of tests whose schedule is at most the reference's: "
        "the reference is policy iteration's discounted optimum, γ = 0.99, and the tired shaker has a schedule "
        "0.2 s shorter in undiscounted time, 50.09 s against 50.28 s), ✓ at most 0.3 s above the reference. "
        f"Memory L = {OTHER_MEMORY}; the second table has every memory.", "",
        *_per_product(reference, shown), "",
        f"| technique | estimator | products | before the step: P(reference) | first product within 0.3 s after "
        f"the step | P(reference), products {SETTLED}–{PRODUCTS} | changes detected per test | "
        "products measured on purpose per test |", "|---|---|---|---|---|---|---|---|"]
    for s in step + long_step:
        within = [p + 1 for p in range(AFTER, len(s.within_tolerance)) if s.within_tolerance[p]]
        lines.append(f"| {s.technique} L={s.memory} | {s.estimator} | {len(s.within_tolerance)} | "
                     f"{np.mean(s.p_reference[:AFTER]):.2f} | {within[0] if within else 'never'} | "
                     f"{np.mean(s.p_reference[SETTLED - 1:PRODUCTS]):.2f} | {s.alarms_per_test:.1f} | "
                     f"{sum(s.probing):.1f} |")
    lines += ["", f"Longest learning between two products: {longest:.2f} s, against cycle times of "
                  f"{min(reference):.1f}–{max(reference):.1f} s.", "", f"![figure 7.2 analogue]({FIGURE.name})", "",
              *_findings(step + long_step), "",
              "**Other changes of the human** (every technique, L = 10): a gradual drift, ×1.3 reached over "
              f"{CHANGE_SPAN} products from product {AFTER + 1} (`--human-change drift`); and a worker tired (×1.3) for "
              f"{CHANGE_SPAN} products from product {AFTER + 1}, fresh again after a break (`--human-change recovery`). "
              "A cell: the first product from which the mean stays within 0.3 s of the reference.", "",
              "| technique | estimator | drift: back from product | recovery: back after tiring | "
              f"recovery: back after the break (product {AFTER + CHANGE_SPAN + 1} on) | changes detected per test "
              "(drift / recovery) |", "|---|---|---|---|---|---|"]
    _, drift, _ = run(TECHNIQUES, [OTHER_MEMORY], PRODUCTS, "drift")
    _, recovery, _ = run(TECHNIQUES, [OTHER_MEMORY], PRODUCTS, "recovery")
    rest = AFTER + CHANGE_SPAN + 1
    for d, r in zip(drift, recovery):
        lines.append(f"| {d.technique} | {d.estimator} | {back_at(d, AFTER + 1, PRODUCTS)} | "
                     f"{back_at(r, AFTER + 1, rest - 1)} | {back_at(r, rest, PRODUCTS)} | "
                     f"{d.alarms_per_test:.1f} / {r.alarms_per_test:.1f} |")
    _, steady, _ = run(["policy-iteration"], memories, STEADY_PRODUCTS, factor=1.0)
    lines += ["", f"**A human who never tires**, {STEADY_PRODUCTS} products, policy iteration, {args.tests} tests "
                  "per memory: the detector's false alarms, and how often each estimator chooses the reference.", "",
              "| memory | estimator | changes detected per 100 products | P(reference), all products |",
              "|---|---|---|---|"]
    for s in steady:
        lines.append(f"| {s.memory} | {s.estimator} | {100 * s.alarms_per_test / STEADY_PRODUCTS:.2f} | "
                     f"{np.mean(s.p_reference):.3f} |")
    lines += ["", f"_Generated by `scripts/adapt_study.py --tests {args.tests} --jobs {args.jobs}`._"]
    write_section(args.out, "adapt_study.py", lines, [SHAKER, DURATIONS])
    return 0


if __name__ == "__main__":
    sys.exit(main())
