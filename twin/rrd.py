"""Rerun recordings (.rrd) that are written whole or not at all: every recording goes through
`write_recording`."""

import warnings
from collections.abc import Callable
from typing import TypeVar

import rerun as rr

from twin.atomic import PendingOutput
from twin.errors import OutputFileError

Logged = TypeVar("Logged")


def write_recording(output: PendingOutput, application_id: str,
                    log: Callable[[rr.RecordingStream], Logged]) -> Logged:
    """Record what `log` logs into `output`'s temporary file, checked complete; returns what `log` returns.

    rerun's file sink reports a failed write (disk full, file too large) only as a log line and
    leaves a truncated file. So the recording is encoded in memory, written with every OSError
    reported, and read back in full — its footer included — before it may replace the target.
    """
    with output.naming_errors():
        recording = rr.RecordingStream(application_id)
        stream = recording.binary_stream()
        logged = log(recording)
        data = stream.read()  # flushes every logged message first
        recording.disconnect()
        data += stream.read() or b""
    output.write_bytes(data)
    _verify_recording(output)
    return logged


def _verify_recording(output: PendingOutput) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a missing footer is only a RerunWarning
        try:
            for _ in rr.chunk.RrdReader(output.tmp).stream():
                pass
        except (RuntimeError, Warning) as error:
            # The first sentence says what is wrong; rerun goes on about its legacy format.
            reason = str(error).replace(str(output.tmp), output.name).split(". ")[0]
            raise OutputFileError(output.name, f"the recording read back is incomplete ({reason})") from None
