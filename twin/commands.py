"""`yumi-cell compile`: a draw.io workflow to its MDP, with the counts a user checks first."""

import argparse

from twin.atomic import validate_output, write_text_atomic
from twin.json_output import json_text
from twin.mdp import compile_workflow


def _compile(args: argparse.Namespace) -> int:
    if args.out is not None:
        validate_output(args.out, [args.workflow], "--out")
    mdp = compile_workflow(args.workflow)
    summary = mdp.summary()
    if args.out is not None:
        write_text_atomic(args.out, json_text(mdp.to_json(), indent=1) + "\n", [args.workflow])
    if args.json:
        print(json_text(summary))
        return 0
    rows = [
        ("workflow", summary["workflow"]),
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
    parser.add_argument("workflow", help="the .drawio file")
    parser.add_argument("--json", action="store_true", help="print the counts as one JSON object")
    parser.add_argument("--out", metavar="MDP_JSON", help="write the whole MDP as JSON to this file")
    parser.set_defaults(func=_compile)
