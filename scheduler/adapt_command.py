"""`yumi-cell adapt`: the dynamic assignment of thesis chapter 7 against a tiring human, with the
figure 7.2 analogue (`--plot`) and the curves as a rerun recording (`--rrd`)."""

import argparse
import io
import os

import numpy as np

from scheduler.adaptation import (DEFAULT_PROBE_HORIZON, HUMAN_CHANGES, TECHNIQUES, TechniqueSummary, adapt,
                                  summarise, tiring_human)
from scheduler.human_model import ESTIMATORS
from scheduler.commands import add_model_arguments
from scheduler.experiments import MAX_JOBS, MAX_RECORD_BYTES, MAX_SEEDS, check_jobs
from twin.atomic import PendingOutput, atomic_outputs, validate_outputs
from twin.commands import add_seed_argument, compile_from_args
from twin.durations import MAX_MEAN_S, read_durations
from twin.errors import YumiCellError
from twin.inputs import size_text
from twin.json_output import json_text
from twin.parallel import add_ray_argument

# Thesis §7 does not say how much slower its worker became. Every human sub-action 30 % slower
# changes the reference schedule of the shaker at table 5.1's means (from about 20 % on; the human
# then gives Place_C1 and Manual_ready to the robot and takes Press_VortexFilter): a step that
# leaves the optimum where it was would test nothing.
DEFAULT_FATIGUE = 1.3
# A worker ten times slower is not tired but stopped, ten times faster not the same worker; within
# these a tired human's mean (at most twin.durations.MAX_MEAN_S) stays far from float overflow.
FATIGUE_RANGE = (0.1, 10.0)
DEFAULT_MEMORIES = (8, 10, 12)
MAX_PRODUCTS = 1000
# Each human sub-action is timed about once a product: a memory longer than ten times the most
# products still holds the table's copies at the end of any run, as a shorter one that long would.
MAX_MEMORY = 10 * MAX_PRODUCTS
MAX_TESTS = MAX_SEEDS
# What a run keeps per test and product (AdaptRun): the schedule's actions as a tuple, its cycle
# time and learning time, with their list slots; every run stays in memory until the summary.
BYTES_PER_PRODUCT = 256
APPLICATION_ID = "yumi_cell_adapt"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "adapt", help="dynamic assignment (thesis chapter 7): re-learn the schedule after every product from "
                      "memories of a tiring human's durations",
        description="After every product the twin's human durations become what an estimator makes of the "
                    "durations measured (the thesis' FIFO memories, or a slowdown shared by the human's sub-actions "
                    "with a change detector), and the schedule is learned again on it; the human slows down after "
                    "--fatigue-after products (as a step, a drift, or for a while). Policy iteration on the true "
                    "durations is the reference.")
    add_model_arguments(parser)
    parser.add_argument("--algorithm", nargs="+", choices=TECHNIQUES, default=["q-learning", "delayed-q"],
                        help="techniques that learn on the twin (default: both learners)")
    parser.add_argument("--estimator", nargs="+", choices=ESTIMATORS, default=["fifo"],
                        help="what the twin makes of the human's measured durations: fifo, the thesis' memories "
                             "(default), or shared-factor, a slowdown shared by the human's sub-actions with a "
                             "CUSUM change detector (scheduler/human_model.py); several side by side")
    parser.add_argument("--memory", nargs="+", type=int, default=list(DEFAULT_MEMORIES), metavar="L",
                        help=f"memory lengths, 1 to {MAX_MEMORY} (default 8 10 12)")
    parser.add_argument("--probe-horizon", type=int, default=DEFAULT_PROBE_HORIZON, metavar="H",
                        help="shared-factor: products a measurement serves, against which a schedule that measures "
                             f"an uncertain human sub-action is weighed; 0 never measures on purpose (default "
                             f"{DEFAULT_PROBE_HORIZON})")
    parser.add_argument("--products", type=int, default=20, metavar="N",
                        help=f"products assembled, 1 to {MAX_PRODUCTS} (default 20)")
    parser.add_argument("--fatigue-after", type=int, default=4, metavar="K",
                        help="the human slows down after product K (default 4)")
    parser.add_argument("--human-change", choices=HUMAN_CHANGES, default="step",
                        help="how the human changes after product K: step (tired from then on, default), drift "
                             "(reaching the factor over --change-products products) or recovery (tired for "
                             "--change-products products, then fresh after a break)")
    parser.add_argument("--change-products", type=int, default=8, metavar="N",
                        help="drift: products to reach the factor; recovery: products tired (default 8)")
    parser.add_argument("--fatigue", type=float, default=DEFAULT_FATIGUE, metavar="F",
                        help=f"factor on every human mean once tired, {FATIGUE_RANGE[0]:g} to {FATIGUE_RANGE[1]:g} "
                             f"(default {DEFAULT_FATIGUE})")
    parser.add_argument("--tests", type=int, default=10, metavar="T",
                        help=f"tests per technique, 1 to {MAX_TESTS} (default 10)")
    parser.add_argument("--tolerance", type=float, default=0.3, metavar="S",
                        help="a mean cycle time within S seconds of the reference is acceptable (default 0.3, §7)")
    add_seed_argument(parser, "the human's drawn durations and the learners")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="J",
                        help=f"parallel processes, 1 to {MAX_JOBS}, no more than the CPUs (default: the CPU count)")
    add_ray_argument(parser)
    parser.add_argument("--plot", metavar="PNG", help="write the figure 7.2 analogue here")
    parser.add_argument("--rrd", metavar="FILE", help="write the curves as a rerun recording")
    parser.set_defaults(func=_adapt)


def _check(args: argparse.Namespace) -> None:
    """Every option in its bounds, before any work."""
    if not 1 <= args.products <= MAX_PRODUCTS:
        raise YumiCellError(f"--products must be 1 to {MAX_PRODUCTS}, got {args.products}")
    if not all(1 <= length <= MAX_MEMORY for length in args.memory):
        raise YumiCellError(f"--memory lengths must be 1 to {MAX_MEMORY}, got {' '.join(map(str, args.memory))}")
    if not 1 <= args.tests <= MAX_TESTS:
        raise YumiCellError(f"--tests must be 1 to {MAX_TESTS}, got {args.tests}")
    check_jobs(args.jobs)
    if not 1 <= args.change_products <= MAX_PRODUCTS:
        raise YumiCellError(f"--change-products must be 1 to {MAX_PRODUCTS}, got {args.change_products}")
    if not 0 <= args.probe_horizon <= MAX_PRODUCTS:
        raise YumiCellError(f"--probe-horizon must be 0 to {MAX_PRODUCTS} products, got {args.probe_horizon}")
    if not 0 <= args.fatigue_after <= args.products:
        raise YumiCellError(f"--fatigue-after must be 0 to --products ({args.products}), got {args.fatigue_after}")
    low, high = FATIGUE_RANGE
    if not low <= args.fatigue <= high:  # NaN fails both comparisons
        raise YumiCellError(f"--fatigue must be a factor from {low:g} to {high:g}, got {args.fatigue:g}")
    if not 0 <= args.tolerance <= MAX_MEAN_S:
        raise YumiCellError(f"--tolerance must be 0 to {MAX_MEAN_S:g} s (the longest a sub-action may last), "
                            f"got {args.tolerance:g}")
    runs = len(set(args.algorithm)) * len(set(args.estimator)) * len(set(args.memory)) * args.tests
    needed = runs * args.products * BYTES_PER_PRODUCT
    if needed > MAX_RECORD_BYTES:
        raise YumiCellError(f"{runs} runs (--algorithm × --estimator × --memory × --tests) of --products {args.products} would "
                            f"keep {size_text(needed)} of records, over the limit of {size_text(MAX_RECORD_BYTES)}: "
                            "use fewer memories, tests or products")


def _check_outputs(args: argparse.Namespace, inputs: list) -> list[str]:
    """The outputs given, before any work: each one writable and not an input, not the same file
    twice (also through links), and matplotlib importable for the figure."""
    given = validate_outputs({"--plot": args.plot, "--rrd": args.rrd}, inputs)
    if args.plot is not None:
        try:
            import matplotlib  # noqa: F401  (only whether it is there; it is used after the run)
        except ImportError:
            raise YumiCellError("--plot: needs matplotlib, which is not installed: "
                                "python3 -m pip install -e '.[plots]'") from None
    return given


def label(summary: TechniqueSummary) -> str:
    """The technique, its estimator where it is not the thesis' FIFO, and the memory."""
    shown = "" if summary.estimator == "fifo" else f" {summary.estimator}"
    return f"{summary.technique}{shown} L={summary.memory}"


def figure_png(reference: list[float], summaries: list[TechniqueSummary], tolerance: float,
               fatigue_after: int) -> bytes:
    """Thesis figure 7.2's analogue as PNG: a row per technique and the reference, a column per
    product; circles larger the closer the mean cycle time is to the reference's, red to green by
    the probability of the reference schedule, boxed when within the tolerance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    products = np.arange(1, len(reference) + 1)
    rows = [("reference (PI, true durations)", list(reference), [1.0] * len(reference), [True] * len(reference))]
    rows += [(label(s), s.mean_cycle_times, s.p_reference, s.within_tolerance) for s in summaries]
    figure, axes = plt.subplots(figsize=(4.0 + 0.42 * len(products), 1.2 + 0.5 * len(rows)))
    for row, (_, means, probabilities, within) in enumerate(rows[::-1]):
        gap = np.abs(np.array(means) - np.array(reference))
        sizes = 260.0 / (1.0 + gap)  # full size on the reference, half a size 1 s away
        axes.scatter(products, [row] * len(products), s=sizes, c=probabilities, cmap="RdYlGn", vmin=0, vmax=1,
                     edgecolors="black", linewidths=0.4, zorder=3)
        boxed = products[np.array(within)]
        axes.scatter(boxed, [row] * len(boxed), s=330, marker="s", facecolors="none", edgecolors="black",
                     linewidths=0.8, zorder=2)
    axes.axvline(fatigue_after + 0.5, color="grey", linestyle="--", linewidth=0.8)
    axes.set_yticks(range(len(rows)), [label for label, *_ in rows[::-1]])
    axes.set_xticks(products)
    axes.set_xlabel("product")
    axes.set_ylim(-0.6, len(rows) - 0.4)
    axes.set_title(f"size: closeness of the mean cycle time to the reference's; colour: P(reference schedule)\n"
                   f"box: within {tolerance:g} s of the reference; dashed: the human tires", fontsize=9)
    figure.colorbar(axes.collections[0], ax=axes, label="P(reference schedule)", fraction=0.03)
    figure.tight_layout()
    image = io.BytesIO()
    figure.savefig(image, format="png", dpi=120)
    plt.close(figure)
    return image.getvalue()


def write_curves(output: PendingOutput, reference: list[float], summaries: list[TechniqueSummary]) -> None:
    """Reference and every technique's mean cycle time and P(reference) per product, on a `product`
    timeline, into `output`'s temporary file."""
    import rerun as rr

    from scheduler.recording import curves_blueprint
    from twin.rrd import write_recording

    products = np.arange(1, len(reference) + 1)

    def log(recording: "rr.RecordingStream") -> None:
        series = {"reference/cycle_time": reference}
        for s in summaries:
            name = f"{s.technique}_{s.estimator}_memory_{s.memory}"
            series[f"{name}/mean_cycle_time"] = s.mean_cycle_times
            series[f"{name}/p_reference"] = s.p_reference
        for entity, values in series.items():
            recording.send_columns(entity, indexes=[rr.TimeColumn("product", sequence=products)],
                                   columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
        recording.send_blueprint(curves_blueprint({
            "Mean cycle time per product (s)": ["reference/cycle_time", *(e for e in series if e.endswith("/mean_cycle_time"))],
            "P(reference) per product": [e for e in series if e.endswith("/p_reference")]}, "product"))

    write_recording(output, APPLICATION_ID, log)


def _adapt(args: argparse.Namespace) -> int:
    _check(args)
    inputs = [args.workflow, args.durations]
    outputs = _check_outputs(args, inputs)
    mdp = compile_from_args(args)
    table = read_durations(args.durations)
    memories = list(dict.fromkeys(args.memory))
    techniques = list(dict.fromkeys(args.algorithm))
    human = tiring_human(mdp, table, args.fatigue_after, args.fatigue, args.human_change, args.change_products)
    reference, runs = adapt(mdp, human, techniques, list(dict.fromkeys(args.estimator)), memories, args.products,
                            args.tests, args.human_var, args.seed, args.jobs, args.probe_horizon)
    summaries = summarise(runs, reference, args.tolerance)
    longest_learning = max(max(run.learning_seconds) for run in runs)
    # Both outputs complete before either replaces its earlier file (a full disk under the
    # recording must not leave a new figure beside an old recording).
    with atomic_outputs(outputs, inputs) as pending:
        files = iter(pending)  # in the order _check_outputs gave them: --plot, then --rrd
        if args.plot is not None:
            next(files).write_bytes(figure_png(reference, summaries, args.tolerance, args.fatigue_after))
        if args.rrd is not None:
            write_curves(next(files), reference, summaries)
    if args.json:
        print(json_text({
            "reference": [{"product": p, "cycle_time": c} for p, c in enumerate(reference, start=1)],
            "techniques": [{"algorithm": s.technique, "estimator": s.estimator, "memory": s.memory,
                            "changes_detected_per_test": s.alarms_per_test, "products": [
                {"product": p, "mean_cycle_time": m, "p_reference": q, "within_tolerance": w, "probing": b}
                for p, (m, q, w, b) in enumerate(zip(s.mean_cycle_times, s.p_reference, s.within_tolerance,
                                                     s.probing), start=1)]}
                for s in summaries],
            "max_learning_wall_time": longest_learning,
            "fatigue": args.fatigue, "fatigue_after": args.fatigue_after, "human_change": args.human_change,
            "change_products": args.change_products, "probe_horizon": args.probe_horizon, "tests": args.tests,
            "tolerance": args.tolerance, "seed": args.seed,
        }))
        return 0
    change = {"step": "", "drift": f", reached over {args.change_products} products",
              "recovery": f" for {args.change_products} products"}[args.human_change]
    print(f"human {args.fatigue:g}x slower after product {args.fatigue_after}{change}; {args.tests} tests per technique; "
          f"mean true cycle time [s], P(reference), '*' within {args.tolerance:g} s of the reference")
    header = f"{'product':>7}  {'reference':>9}" + "".join(f"  {label(s):>36}" for s in summaries)
    print(header)
    for index, cycle in enumerate(reference):
        cells = "".join(f"  {s.mean_cycle_times[index]:>27.2f} {s.p_reference[index]:>4.1f} "
                        f"{'*' if s.within_tolerance[index] else ' ':>2}" for s in summaries)
        print(f"{index + 1:>7}  {cycle:>9.2f}{cells}")
    print(f"longest learning between two products {longest_learning:.2f} s, against a reference cycle of "
          f"{min(reference):.1f}-{max(reference):.1f} s")
    for option, what in (("plot", "figure"), ("rrd", "curves")):
        if getattr(args, option) is not None:
            print(f"{what} written to {getattr(args, option)}")
    return 0
