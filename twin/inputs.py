"""Input files read whole, within a size limit: every file a command reads (a workflow, a product's
TOML, a durations table, a schedule) comes through `read_input`, so that a device, a FIFO or a huge
file given as one is a one-line error naming it, never a hang or a MemoryError."""

import os
import stat
from collections.abc import Callable

from twin.errors import InputFileError

# The largest bundled input is a workflow of 28 kB; 16 MiB is hundreds of times any real one, and
# still read in a fraction of a second.
MAX_INPUT_BYTES = 16 * 1024 * 1024

# What a reader raises for a message about the file (its own error class, naming the file).
Refusal = Callable[[str], Exception]


def read_input(path: str | os.PathLike[str], refusal: Refusal | None = None, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; anything else raises
    `refusal(message)` (by default an InputFileError naming the file)."""
    refuse = refusal or (lambda message: InputFileError(path, message))
    try:
        # O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer, for ever.
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as failure:
        raise refuse(f"cannot be read ({failure.strerror or failure})") from None
    mode = os.fstat(descriptor).st_mode
    if not stat.S_ISREG(mode):
        os.close(descriptor)
        raise refuse(f"is {'a folder' if stat.S_ISDIR(mode) else 'a device, FIFO or socket'}, not a file")
    with os.fdopen(descriptor, "rb") as handle:
        try:
            data = handle.read(limit + 1)
        except OSError as failure:
            raise refuse(f"cannot be read ({failure.strerror or failure})") from None
    if len(data) > limit:
        raise refuse(f"is larger than {limit // (1024 * 1024)} MiB, far beyond any input of its kind")
    return data


def read_input_text(path: str | os.PathLike[str], refusal: Refusal | None = None,
                    limit: int = MAX_INPUT_BYTES) -> str:
    """`read_input` decoded as UTF-8."""
    data = read_input(path, refusal, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise (refusal or (lambda message: InputFileError(path, message)))("is not a UTF-8 text file") from None
