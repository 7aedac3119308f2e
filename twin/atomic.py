"""Output files: checked before they are written, and written atomically — a result either appears
whole or the previous file is left untouched.

Every command with outputs checks them with `validate_output` before its work and writes them
through `atomic_outputs`.
"""

import os
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path

from twin.errors import OutputFileError
from twin.interrupts import raise_if_signalled

PathArg = str | os.PathLike[str]


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file, also through hard and symbolic links."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return a.resolve() == b.resolve()


def refuse_empty_path(path: PathArg, option: str) -> None:
    """An empty path (`--out ''`) names no file; argparse passes it on as a value like any other."""
    if os.fspath(path) == "":
        raise OutputFileError(option, "the output path is empty")


def validate_output(path: PathArg, inputs: Sequence[PathArg] = (), option: str = "output") -> Path:
    """The file that output `path` (given as `option`) will replace.

    Refuses an empty path, an existing target that is not a regular file (a directory, a device,
    a FIFO: replacing it by a file is never what was meant) and a target that is one of `inputs`.
    A symbolic link is followed: the file it points to is replaced and the link kept.
    """
    refuse_empty_path(path, option)
    if os.fspath(path).endswith(("/", os.sep)):
        # Path() drops the slash: `--out results/` would otherwise become a file named `results`.
        raise OutputFileError(path, "ends in / and so names a folder; give the file's name")
    try:
        target = Path(path).resolve()
    except (OSError, RuntimeError) as error:  # RuntimeError: a symbolic link loop
        raise OutputFileError(path, f"cannot be resolved ({getattr(error, 'strerror', None) or error})") from None
    if target.exists() and not target.is_file():
        raise OutputFileError(path, "exists and is not a regular file; refusing to replace it")
    for source in inputs:
        if _same_file(target, Path(source)):
            raise OutputFileError(path, f"is the input {source}; refusing to overwrite it")
    _probe_folder(path, target)
    return target


def validate_outputs(outputs: dict[str, PathArg | None], inputs: Sequence[PathArg] = ()) -> list[PathArg]:
    """The outputs given (`None`: not asked for), keyed by their option, all checked before any work:
    each as by `validate_output`, and no file given twice (also through links), which would keep
    only the last one written."""
    given = [(option, path) for option, path in outputs.items() if path is not None]
    targets = [validate_output(path, inputs, option) for option, path in given]
    for i, (option, path) in enumerate(given):
        for (other, _), target in zip(given[:i], targets[:i]):
            if _same_file(targets[i], target):
                raise OutputFileError(path, f"is also the {other} output; give {option} a file of its own")
    return [path for _, path in given]


def _probe_folder(path: PathArg, target: Path) -> None:
    """Refuse, before any long work, a target whose folder cannot take a new file: its nearest
    existing ancestor (the missing folders are created on writing) is not a folder, or a probe file
    cannot be made there (permissions, read-only mounts and ACLs alike; os.access proves nothing
    for root)."""
    folder = target.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise OutputFileError(path, f"cannot be written: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=folder)
    except OSError as error:
        raise OutputFileError(path, f"cannot be written ({error.strerror or error})") from None
    os.close(fd)
    os.unlink(probe)


@contextmanager
def _errors_naming(name: str) -> Iterator[None]:
    """Turn an OSError (disk full, file too large, …) into an error naming output `name`; the
    temporary file's name would mean nothing to the user."""
    try:
        yield
    except OSError as error:
        raise OutputFileError(name, f"cannot be written ({error.strerror or error})") from None


@dataclass(frozen=True)
class PendingOutput:
    """One output being produced: written to `tmp` beside `target`, which it replaces on commit.
    `name` is the path as the user gave it, for messages."""

    name: str
    target: Path
    tmp: Path

    def naming_errors(self) -> AbstractContextManager[None]:
        """Report any OSError in the block as an error naming this output."""
        return _errors_naming(self.name)

    def write_bytes(self, data: bytes) -> None:
        with self.naming_errors(), open(self.tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())

    def write_text(self, text: str) -> None:
        self.write_bytes(text.encode("utf-8"))


def _pending(name: str, target: Path) -> PendingOutput:
    with _errors_naming(name):
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        os.close(fd)
        tmp = Path(tmp_name)
        # mkstemp makes the file private (0600); give the result the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        try:
            tmp.chmod(target.stat().st_mode & 0o777 if target.exists() else 0o666 & ~umask)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
    return PendingOutput(name, target, tmp)


@contextmanager
def atomic_outputs(paths: Sequence[PathArg], inputs: Sequence[PathArg] = ()) -> Iterator[list[PendingOutput]]:
    """One PendingOutput per path, each to be written in full by the block.

    Only when the block succeeds are the targets replaced, each in one rename, all at its end;
    otherwise every earlier file is left as it was. No temporary file is left either way.
    """
    targets = [validate_output(path, inputs) for path in paths]
    for i, target in enumerate(targets):
        if any(_same_file(target, other) for other in targets[:i]):
            raise OutputFileError(paths[i], "is given as two outputs")
    outputs: list[PendingOutput] = []
    try:
        for path, target in zip(paths, targets):
            outputs.append(_pending(os.fspath(path), target))
        yield outputs
        raise_if_signalled()  # a signal whose raise was swallowed during the block: commit nothing
        for output in outputs:
            with output.naming_errors():
                os.replace(output.tmp, output.target)
    finally:
        for output in outputs:
            output.tmp.unlink(missing_ok=True)


def write_text_atomic(path: PathArg, text: str, inputs: Sequence[PathArg] = ()) -> None:
    """Write `text` to `path` atomically (UTF-8), refusing a path that is one of `inputs`."""
    with atomic_outputs([path], inputs) as (output,):
        output.write_text(text)


def validate_output_folder(path: PathArg, option: str) -> Path:
    """The folder that output `path` (given as `option`) will be: absent or empty, so that what a
    command writes there replaces nothing the user had."""
    refuse_empty_path(path, option)
    target = Path(path).resolve()
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise OutputFileError(path, "exists and is not an empty folder; give a new one")
    _probe_folder(path, target / "probe")
    return target


@contextmanager
def atomic_folder(path: PathArg, option: str) -> Iterator[Path]:
    """A temporary folder beside `path` for the block to fill; it becomes `path` (absent or empty)
    only when the block succeeds, and is removed otherwise."""
    import shutil

    target = validate_output_folder(path, option)
    target.parent.mkdir(parents=True, exist_ok=True)
    with _errors_naming(os.fspath(path)):
        scratch = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield scratch
        raise_if_signalled()
        with _errors_naming(os.fspath(path)):
            if target.exists():
                target.rmdir()
            os.replace(scratch, target)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
