"""Rerun recordings (.rrd) that are written whole or not at all: every recording goes through
`write_recording`."""

import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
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


@dataclass(frozen=True)
class RecordingParts:
    """The folder where each run's recording is written before they are merged into `output` (as
    the user named it): beside the output, on the disk the user chose for it, so that a full disk
    is reported as the output's and no temporary folder elsewhere is needed."""

    folder: Path
    output: str

    def write(self, index: int, data: bytes) -> None:
        try:
            (self.folder / f"run-{index:05d}.rrd").write_bytes(data)
        except OSError as error:
            raise OutputFileError(self.output, f"cannot be written (the recording of part {index + 1}: "
                                               f"{error.strerror or error})") from None

    def paths(self) -> list[Path]:
        return sorted(self.folder.glob("run-*.rrd"))


@contextmanager
def recording_parts(output: str) -> Iterator[RecordingParts]:
    """A hidden folder beside `output` for the runs' recordings, removed afterwards whatever happens."""
    target = Path(output).resolve()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".parts", dir=target.parent))
    except OSError as error:
        raise OutputFileError(output, f"cannot be written ({error.strerror or error})") from None
    try:
        yield RecordingParts(folder, output)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
