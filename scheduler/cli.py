"""The `yumi-cell` command: one sub-command per user task, registered by the package that owns it."""

import argparse
import os
import signal
import sys
from collections.abc import Sequence
from contextlib import nullcontext

from twin.errors import YumiCellError
from twin.parallel import on_ray
from twin.products import fill_product_defaults


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command of the three packages."""
    # Imported here so that each package owns the sub-commands of its domain.
    from cell import commands as cell_commands
    from scheduler import commands as scheduler_commands
    from scheduler import adapt_command, play_command
    from twin import commands as twin_commands

    parser = argparse.ArgumentParser(
        prog="yumi-cell",
        description="Simulation and RL scheduling of an ABB YuMi collaborative assembly cell.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (twin_commands, scheduler_commands, adapt_command, play_command, cell_commands):
        module.register(subparsers)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main process so that it stops as on Ctrl-C, its workers included."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run one sub-command; user errors are one line on stderr and exit code 2."""
    args = build_parser().parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        fill_product_defaults(args)
        # Sweeps go to a Ray cluster with --ray (train, adapt, calibrate), to local processes otherwise.
        with on_ray(args.ray or None) if getattr(args, "ray", None) is not None else nullcontext():
            return int(args.func(args) or 0)
    except YumiCellError as error:
        print(f"yumi-cell {args.command}: error: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader (e.g. `| head`) has gone: stop quietly, as other command-line tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as error:
        print(f"yumi-cell {args.command}: error: {error.filename or ''}: {error.strerror or error}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt as interrupt:
        terminated = isinstance(interrupt, Terminated)
        print(f"yumi-cell {args.command}: interrupted{' (SIGTERM)' if terminated else ''}",
              file=sys.stderr)
        return 128 + (signal.SIGTERM if terminated else signal.SIGINT)  # as a shell reports it
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
