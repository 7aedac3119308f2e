"""Input files read with a bound: a regular file of at most a given size, as UTF-8 text.

An unbounded read of `/dev/zero` runs until memory runs out, and opening a FIFO waits for a writer
that may never come; neither is a file a user means as an input.
"""

import os
import stat
from pathlib import Path

from twin.errors import InputFileError


def size_text(n_bytes: int) -> str:
    """A byte count as the user reads it in a bound (4 MiB, 512 KiB)."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes} bytes"


def read_text_bounded(path: str | Path, limit: int, what: str) -> str:
    """The UTF-8 text of input `path` (a `what`, for messages), refused as an InputFileError when it
    is not a regular file or holds more than `limit` bytes; nothing beyond `limit` + 1 bytes is read."""
    try:
        # O_NONBLOCK: a FIFO opens at once instead of waiting for a writer, and is then refused.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as error:
        raise InputFileError(path, f"cannot be read ({error.strerror or error})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise InputFileError(path, f"is not a regular file (a folder, a device or a FIFO); a {what} "
                                       "is read from a file")
        chunks, size = [], 0
        while size <= limit and (chunk := os.read(fd, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
        data = b"".join(chunks)
    except OSError as error:
        raise InputFileError(path, f"cannot be read ({error.strerror or error})") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise InputFileError(path, f"is larger than {size_text(limit)}, the most a {what} may be")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputFileError(path, "not a UTF-8 text file") from None
