"""The `yumi-cell` command: one sub-command per user task, registered by the package that owns it.

This module imports almost nothing at its top: SIGINT and SIGTERM are handled first, and the
commands' modules (numpy, MuJoCo, …) imported after, so that a signal during their import (the
first second of a command) also gives the one line and 130 or 143.
"""

import os
import signal
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from twin.errors import YumiCellError
from twin.interrupts import first_signal, raise_if_signalled, raise_signals, record_signals, saved

if TYPE_CHECKING:
    import argparse


def build_parser() -> "argparse.ArgumentParser":
    """The argument parser with every sub-command of the three packages."""
    import argparse

    # Imported here so that each package owns the sub-commands of its domain.
    from cell import commands as cell_commands
    from scheduler import commands as scheduler_commands
    from scheduler import adapt_command, play_command
    from twin import commands as twin_commands

    class OneLineParser(argparse.ArgumentParser):
        """argparse's refusals as the project's errors: one line and exit 2, without the usage block
        (which `--help` shows)."""

        def error(self, message: str) -> None:  # type: ignore[override]
            self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    parser = OneLineParser(
        prog="yumi-cell",
        description="Simulation and RL scheduling of an ABB YuMi collaborative assembly cell.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (twin_commands, scheduler_commands, adapt_command, play_command, cell_commands):
        module.register(subparsers)
    return parser


def _named(arguments: Sequence[str]) -> str:
    """`yumi-cell <command>` for the lines of a signal that comes before `arguments` are parsed: the
    command is their first word that is no option, if any."""
    command = next((argument for argument in arguments if not argument.startswith("-")), None)
    return f"yumi-cell {command}" if command else "yumi-cell"


def _run(args: "argparse.Namespace") -> int:
    from contextlib import nullcontext

    from twin.parallel import on_ray
    from twin.products import fill_product_defaults

    fill_product_defaults(args)
    # Sweeps go to a Ray cluster with --ray (train, adapt, calibrate), to local processes otherwise.
    with on_ray(args.ray or None) if getattr(args, "ray", None) is not None else nullcontext():
        return int(args.func(args) or 0)


def _report(name: str, error: YumiCellError | OSError) -> int:
    """The one line of a user error, and the exit status."""
    if isinstance(error, BrokenPipeError):
        # The reader (e.g. `| head`) has gone: stop quietly, as other command-line tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    if isinstance(error, OSError):
        print(f"{name}: error: {error.filename or ''}: {error.strerror or error}", file=sys.stderr)
    else:
        print(f"{name}: error: {error}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run one sub-command; a user error is one line on stderr and exit code 2, SIGINT and SIGTERM
    one line and 130 or 143 (as a shell reports them), whenever they come."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    name = _named(arguments)
    restore = saved()
    try:
        raise_signals()
        try:
            args = build_parser().parse_args(arguments)
            name = f"yumi-cell {args.command}"
            code = _run(args)
        except (YumiCellError, OSError) as error:
            raise_if_signalled()  # a signal came first (its raise swallowed): it is what stopped the command
            code = _report(name, error)
        except Exception:
            # A signal raised inside a C extension's initialisation comes out as its ImportError
            # ("initialization failed"): the signal is what stopped the command.
            raise_if_signalled()
            raise
        raise_if_signalled()
        return code
    except KeyboardInterrupt:
        record_signals()  # a second signal must not break the one line
        signum = first_signal() or signal.SIGINT
        print(f"{name}: interrupted{' (SIGTERM)' if signum == signal.SIGTERM else ''}",
              file=sys.stderr)
        return 128 + signum
    finally:
        restore()


def console() -> None:
    """The console script and `python3 -m scheduler.cli`: exit with `main`'s status. A signal after
    `main` (while the interpreter shuts down) is only recorded: the command has ended or said its line."""
    record_signals()
    code = main()
    if first_signal() is not None:
        # The command has said its line: nothing of the interpreter's finalisation (an interrupt a
        # library kept and raises at exit, atexit handlers) may write more or change the status.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
