"""Several products at once (issue 23, thesis chapter 8): one product at a time against the pipelined
schedule for N = 1 to 6 shakers, planned (`plan --dispatch pipeline`) and executed in the physics
cell (`play --dispatch pipeline`), with throughput and utilisation; the same with a second caps
support added to the product's data; the periodic schedule of a long run. Writes its section of
docs/results.md (between its markers; the rest of the file is left as it is).

    PYTHONPATH=. python scripts/pipeline_study.py [--products 6] [--second-support 0.26,0.0] [--out docs/results.md]
"""

import argparse
import contextlib
import io
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from scheduler.cli import main as yumi_cell  # noqa: E402
from _sections import write_section  # noqa: E402  (this folder's)
from twin.atomic import validate_output  # noqa: E402

SHAKER = ROOT / "assets" / "products" / "shaker"
DURATIONS = SHAKER / "calibrated.toml"
# Thesis table 5.9: the optimal synchronous schedule's throughput, one product at a time.
THESIS_TH = 82.63


def _run(*argv: str) -> dict:
    """One yumi-cell command's JSON (its progress lines go to this script's stderr)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = yumi_cell(list(argv))
    if code not in (0, 1):
        raise SystemExit(f"yumi-cell {' '.join(argv)} exited {code}")
    return json.loads(out.getvalue())


def _with_second_support(folder: Path, at: tuple[float, float]) -> Path:
    """The shaker's folder copied with a second caps support at `at` (a line of its product file)."""
    copy = folder / "shaker_two_supports"
    shutil.copytree(SHAKER, copy)
    product_file = copy / "product.toml"
    text = product_file.read_text(encoding="utf-8")
    product_file.write_text(text.replace("[fixtures.caps_support]\n",
                                         f"[fixtures.caps_support]\ncopies = [[{at[0]}, {at[1]}]]\n", 1),
                            encoding="utf-8")
    return copy


def _rows(product: Path, products: int, folder: Path) -> list[dict]:
    rows = []
    for n in range(1, products + 1):
        print(f"pipeline_study: {product.name}, {n} product(s)", file=sys.stderr)
        plan = _run("plan", "--product", str(product), "--durations", str(DURATIONS), "--products", str(n),
                    "--dispatch", "pipeline", "--json")
        schedule = folder / f"{product.name}_{n}.json"
        schedule.write_text(json.dumps(plan), encoding="utf-8")
        play = _run("play", "--product", str(product), "--durations", str(DURATIONS), "--dispatch", "pipeline",
                    "--schedule", str(schedule), "--rrd", str(folder / f"{product.name}_{n}.rrd"), "--json")
        rows.append({"plan": plan, "play": play})
    return rows


def _table(rows: list[dict]) -> list[str]:
    lines = ["| N | one at a time, planned s | pipelined, planned s | proven | executed s | executed/planned | "
             "complete, in box | TH planned /h | TH executed /h | YuMiR | YuMiL | Human | caps support |",
             "|---:|---:|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for row in rows:
        plan, play = row["plan"], row["play"]
        n = plan["products"]
        u = plan["utilisation"]
        proven = "optimal" if plan["optimal"] else f"bound {plan['bound']:.1f}"
        lines.append(
            f"| {n} | {plan['one_at_a_time']['makespan']:.2f} | {plan['makespan']:.2f} | {proven} | "
            f"{play['makespan']:.2f} | {play['makespan'] / plan['makespan']:.3f} | "
            f"{play['completed']}, {play['in_box']} of {n} | {3600 * n / plan['makespan']:.1f} | "
            f"{3600 * n / play['makespan']:.1f} | {u['YuMiR']:.2f} | {u['YuMiL']:.2f} | {u['Human']:.2f} | "
            f"{u['caps_support']:.2f} |")
    return lines


def _failures(rows: list[dict], where: str) -> list[str]:
    """Each failed sub-action of the runs, as a line: the run, the product, who, what and why."""
    return [f"  - {where}, {row['plan']['products']} products: product {step['product']}'s {step['sub_action']} "
            f"({step['agent']}): `{step['cause']}`, {step['detail']}"
            for row in rows for step in row["play"]["steps"] if not step["ok"]]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--products", type=int, default=6)
    parser.add_argument("--second-support", default="0.26,0.0", help="x,y of a second caps support (m)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    args = parser.parse_args()
    at = tuple(float(v) for v in args.second_support.split(","))
    validate_output(str(args.out), [DURATIONS], "--out")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        one = _rows(SHAKER, args.products, folder)
        two = _rows(_with_second_support(folder, at), args.products, folder)
        print("pipeline_study: the periodic schedule", file=sys.stderr)
        periodic = _run("plan", "--product", str(SHAKER), "--durations", str(DURATIONS), "--dispatch", "pipeline",
                        "--periodic", "--json")
    alone = one[0]["plan"]["makespan"]
    failures = _failures(one, "one caps support") + _failures(two, "two caps supports")
    steady = periodic["periodic"]
    section = [
        "", "## Beyond the thesis: several shakers at once (chapter 8's next step)", "",
        "`yumi-cell plan --products N --dispatch pipeline` schedules N shakers through the cell at once "
        "(OR-Tools CP-SAT, `scheduler/pipeline.py`): the sub-agents, the fixtures each product holds "
        "(`cell/resources.py`: the caps support from Place_C1 to Screw_C2, the hand press from Place_Glass "
        "to the end of Press_Glass, the glasses' warehouse from Press_Glass to Place_inBox) and the space "
        "between the arms (one arm's sub-action at a time at the caps support and the manuals) shared; "
        "`play --dispatch pipeline --schedule` executes that plan in the physics cell. Durations: "
        f"`{DURATIONS.relative_to(ROOT)}`. Utilisation is the planned busy share of the makespan.", "",
        *_table(one), "",
        f"The same with a second caps support at ({at[0]}, {at[1]}) m, the product file's data alone "
        "(`copies = [[x, y]]` in `[fixtures.caps_support]`); its utilisation is the two supports' together:", "",
        *_table(two), "",
        f"Periodic schedule (a long run's steady state, `--periodic`): takt {steady['takt']:.3f} s "
        f"({'the shortest to 0.05 s' if steady['optimal'] else 'bound ' + format(steady['bound'], '.3f') + ' s'}), "
        f"each product spanning {steady['span']:.2f} s: {steady['throughput_per_hour']:.1f} products/h, against "
        f"{3600 / alone:.1f} one product at a time (the event-driven optimum, {alone:.3f} s) and the thesis' "
        f"{THESIS_TH} products/h (table 5.9: synchronous steps, one product at a time, RobotStudio's robot "
        "durations).", "",
        "Why the pipeline gains what it gains:",
        "- One product at a time, each sub-agent waits a third to a half of every cycle for the others; "
        "products at once fill those waits, until a shared resource is busy all the time. Here that is the "
        "human (the busiest sub-agent: its utilisation approaches 1) and the caps support, held from the "
        "first cap placed to the upper part screwed on.",
        "- The physics set the fixture model: a glass set back into its warehouse cell beside another "
        "product's finished shaker could not be reached past it (product 2's Press_Glass touched shaker 1's "
        "large cap), and the two arms working at neighbouring elements between them met; both became "
        "resources of the plan, and the arms also wait for each other in the cell (an interlock). Every "
        "constraint costs time the issue's model (caps support and hand press only) did not count: its "
        "66.06 / 92.71 s for 2 / 3 products are ours with its fixture model "
        "(tests/test_scheduler_pipeline.py), ours with the cell's are longer.",
        "- Executed against planned: the human's durations are drawn (variance 0.25 s²), the robot's come "
        "from the physics of that run, and an arm waits for the other where they would meet.",
        "- The arms' screwing holds: a thread is self-locking in the model (`cell/scene.py`: its turn follows "
        "its advance, and its friction is as stiff as the contacts), so a shaker lifted by its small cap, "
        "screwed on by the arms, stays screwed home.",
        "- What the cell fails, run by run:" if failures else
        "- Every product of every run above is complete and in its box, every sub-action ok.",
        *failures,
        "- Against the thesis' 82.63 products/h: its schedule is synchronous (each step waits for its "
        "slowest sub-agent) and one product at a time; the event-driven optimum alone gains the steps' "
        "waits, the pipeline the waits between products.", "",
        f"_Generated by `scripts/pipeline_study.py --products {args.products}`._"]
    write_section(args.out, "pipeline_study.py", section, [DURATIONS])
    return 0


if __name__ == "__main__":
    sys.exit(main())
