"""`yumi-cell compile`: a draw.io workflow to its MDP, with the counts a user checks first."""

import argparse
import sys

from twin.atomic import validate_output, write_text_atomic
from twin.json_output import json_text
from twin.mdp import DEFAULT_MAX_STATES, AssemblyMDP, compile_workflow
from twin.products import add_product_argument


def add_workflow_arguments(parser: argparse.ArgumentParser) -> None:
    """The product, its workflow (the product's unless given) and the options that choose how it
    is read (compile, plan, train, adapt, play)."""
    add_product_argument(parser)
    parser.add_argument("workflow", nargs="?", default=None, help="the .drawio file (default: the product's)")
    parser.add_argument("--page", metavar="NAME_OR_INDEX",
                        help="the page of a multi-page drawing: its name, or its number (1 is the "
                             "first, the default)")
    parser.add_argument("--max-states", type=int, default=DEFAULT_MAX_STATES, metavar="N",
                        help=f"refuse a workflow of more than N WIPs before compiling it "
                             f"(default {DEFAULT_MAX_STATES:,})")


def add_seed_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--seed S`: numpy's generators take a non-negative integer; anything else is refused here."""
    parser.add_argument("--seed", type=_seed, default=0, metavar="S", help=f"seed of {what} (default 0)")


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is a non-negative whole number, got {value}")
    return value


def compile_from_args(args: argparse.Namespace) -> AssemblyMDP:
    """Compile the workflow the arguments name; say on stderr which pages were left unread."""
    mdp = compile_workflow(args.workflow, page=args.page, max_states=args.max_states)
    warn_ignored_pages(args, mdp)
    return mdp


def warn_ignored_pages(args: argparse.Namespace, mdp: AssemblyMDP) -> None:
    """One line on stderr naming the pages of a multi-page drawing that were not read."""
    if mdp.ignored_pages:
        others = ", ".join(f"'{name}'" for name in mdp.ignored_pages)
        print(f"yumi-cell {args.command}: warning: {mdp.source}: read page '{mdp.page}', ignored "
              f"pages {others} (choose one with --page)", file=sys.stderr)


def _compile(args: argparse.Namespace) -> int:
    if args.out is not None:
        validate_output(args.out, [args.workflow], "--out")
    mdp = compile_from_args(args)
    summary = mdp.summary()
    if args.out is not None:
        write_text_atomic(args.out, json_text(mdp.to_json(), indent=1) + "\n", [args.workflow])
    if args.json:
        print(json_text(summary))
        return 0
    rows = [
        ("workflow", summary["workflow"]),
        ("page", summary["page"]),
        ("sub-agents", ", ".join(summary["sub_agents"])),
        ("independent branches", summary["branches"]),
        ("states", f"{summary['states']} (initial and absorbing included)"),
        ("actions", f"{summary['actions']} distinct action vectors"),
        ("state-action pairs", f"{summary['state_action_pairs']} admissible"),
    ] + ([("MDP written to", args.out)] if args.out is not None else [])
    for name, value in rows:
        print(f"{name:<22}{value}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the twin's sub-commands."""
    parser = subparsers.add_parser("compile", help="compile a draw.io workflow into its MDP",
                                   description="Compile a draw.io workflow into the assembly MDP.")
    add_workflow_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the counts as one JSON object")
    parser.add_argument("--out", metavar="MDP_JSON", help="write the whole MDP as JSON to this file")
    parser.set_defaults(func=_compile)
