"""Input files read whole, within a size limit: every file a command reads (a workflow, a product's
TOML, a fixture's MJCF, a durations table, a schedule) comes through `read_input`, so that a
device, a FIFO or a huge file given as one is a one-line error naming it, never a hang or a
MemoryError (an unbounded read of /dev/zero runs until memory runs out; opening a FIFO waits for a
writer that may never come)."""

import os
import stat
import tomllib
from collections.abc import Callable

from twin.errors import InputFileError

# The largest bundled input is a workflow of 28 kB; 16 MiB is hundreds of times any real one, and
# still read in a fraction of a second.
MAX_INPUT_BYTES = 16 * 2**20

# What a reader raises for a message about the file: its own error class, naming the file.
Refusal = Callable[[str], Exception]


def size_text(n_bytes: int) -> str:
    """A byte count as the user reads it in a bound (4 MiB, 512 KiB)."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes} bytes"


def read_input(path: str | os.PathLike[str], refusal: Refusal | None = None, limit: int = MAX_INPUT_BYTES,
               what: str = "input file") -> bytes:
    """The bytes of the regular file `path` (a `what`, for messages), at most `limit` of them; anything
    else raises `refusal(message)` (by default an InputFileError naming the file). Nothing beyond
    `limit` + 1 bytes is read."""
    refuse = refusal or (lambda message: InputFileError(path, message))
    try:
        # O_NONBLOCK: a FIFO opens at once instead of waiting for a writer, and is then refused.
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as error:
        raise refuse(f"cannot be read ({error.strerror or error})") from None
    try:
        if not stat.S_ISREG(os.fstat(descriptor).st_mode):
            raise refuse(f"is not a regular file (a folder, a device or a FIFO); a {what} is read from a file")
        chunks, size = [], 0
        while size <= limit and (chunk := os.read(descriptor, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
    except OSError as error:
        raise refuse(f"cannot be read ({error.strerror or error})") from None
    finally:
        os.close(descriptor)
    if size > limit:
        raise refuse(f"is larger than {size_text(limit)}, the most a {what} may be")
    return b"".join(chunks)


def read_input_text(path: str | os.PathLike[str], refusal: Refusal | None = None, limit: int = MAX_INPUT_BYTES,
                    what: str = "input file") -> str:
    """`read_input` decoded as UTF-8."""
    refuse = refusal or (lambda message: InputFileError(path, message))
    try:
        return read_input(path, refuse, limit, what).decode("utf-8")
    except UnicodeDecodeError:
        raise refuse("not a UTF-8 text file") from None


def read_toml(path: str | os.PathLike[str], refusal: Refusal | None = None, limit: int = MAX_INPUT_BYTES,
              what: str = "TOML file") -> dict:
    """`read_input_text` parsed as TOML; a syntax error, or nesting deeper than Python's recursion
    (tomllib parses nested arrays and tables recursively), is a refusal too."""
    refuse = refusal or (lambda message: InputFileError(path, message))
    text = read_input_text(path, refuse, limit, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise refuse(f"not valid TOML: {error}") from None
    except RecursionError:
        raise refuse(f"nested too deeply to be a {what}") from None
