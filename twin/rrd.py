"""Rerun recordings (.rrd) that are written whole or not at all: every recording goes through
`write_recording`."""

import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import rerun as rr

from twin.atomic import PendingOutput
from twin.errors import OutputFileError

Logged = TypeVar("Logged")


def record_in_memory(application_id: str, log: Callable[[rr.RecordingStream], Logged],
                     recording_id: str | None = None) -> tuple[bytes, Logged]:
    """The encoded recording of what `log` logs (footer included), and what `log` returns."""
    recording = rr.RecordingStream(application_id, recording_id=recording_id)
    stream = recording.binary_stream()
    try:
        logged = log(recording)
    finally:
        # Read out even when `log` fails: a stream dropped with data in it prints rerun's WARN line
        # after the command's own error.
        data = stream.read()  # flushes every logged message first
        recording.disconnect()
    return data + (stream.read() or b""), logged


def write_recording(output: PendingOutput, application_id: str,
                    log: Callable[[rr.RecordingStream], Logged]) -> Logged:
    """Record what `log` logs into `output`'s temporary file, checked complete; returns what `log` returns.

    rerun's file sink reports a failed write (disk full, file too large) only as a log line and
    leaves a truncated file. So the recording is encoded in memory, written with every OSError
    reported, and read back in full — its footer included — before it may replace the target.
    """
    with output.naming_errors():
        data, logged = record_in_memory(application_id, log)
    output.write_bytes(data)
    _verify_recording(output)
    return logged


def merge_recordings(parts: list[Path], output: PendingOutput) -> None:
    """Merge recordings of one recording id (e.g. written by several processes) into `output`,
    checked complete like any recording (a merely concatenated .rrd is not readable)."""
    completed = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", *map(str, parts),
                                "-o", str(output.tmp)], capture_output=True, text=True)
    if completed.returncode != 0:
        reason = (completed.stderr.strip().splitlines() or ["rerun rrd merge failed"])[-1]
        raise OutputFileError(output.name, f"the recordings could not be merged ({reason})")
    _verify_recording(output)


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
