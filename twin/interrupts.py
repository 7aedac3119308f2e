"""Ctrl-C (SIGINT) and SIGTERM as exceptions in the main process, and a record of them that no
swallowed exception can lose.

Python runs a signal's handler wherever the main thread happens to be, also inside a callback whose
exceptions it only prints ("Exception ignored in …": a weakref callback, as importlib has, or a
__del__): the exception raised there is lost. So each signal is also recorded, and
`raise_if_signalled` raises it again where it must not go unnoticed: before an output is committed,
and when a command ends. This module imports nothing heavy: the CLI installs it before any other
import.
"""

import signal
import sys
from collections.abc import Callable

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main process so that it stops as on Ctrl-C, its workers included."""


# The signals received since `raise_signals`, first first.
_received: list[int] = []


def _interrupt(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _record(signum: int, frame: object) -> None:
    _received.append(signum)


def _record_and_raise(signum: int, frame: object) -> None:
    _received.append(signum)
    raise _interrupt(signum)


def saved() -> Callable[[], None]:
    """A function that puts back the present handling of SIGINT, SIGTERM and unraisable exceptions."""
    previous = {signum: signal.getsignal(signum) for signum in SIGNALS}
    hook = sys.unraisablehook

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = hook

    return restore


def raise_signals() -> None:
    """From now on SIGINT and SIGTERM are recorded and raised (KeyboardInterrupt, Terminated); the
    signals recorded before are forgotten."""
    _received.clear()
    hook = sys.unraisablehook

    def unraisable(info: "sys.UnraisableHookArgs") -> None:
        # A signal's raise that Python swallowed is recorded and raised again: no traceback for it.
        if not (isinstance(info.exc_value, KeyboardInterrupt) and _received):
            hook(info)

    sys.unraisablehook = unraisable
    for signum in SIGNALS:
        signal.signal(signum, _record_and_raise)


def record_signals() -> None:
    """From now on SIGINT and SIGTERM are only recorded: once a command's exit is under way, a
    second signal must not interrupt its one line."""
    for signum in SIGNALS:
        signal.signal(signum, _record)


def first_signal() -> int | None:
    """The first signal recorded, which decides the exit status; None when there was none."""
    return _received[0] if _received else None


def raise_if_signalled() -> None:
    """Raise the first recorded signal's interrupt again, in case its own raise was swallowed."""
    if _received:
        raise _interrupt(_received[0])
