"""Independent runs (learning seeds, calibration runs) over local worker processes, with a progress
line on stderr: the one executor of the project's sweeps.

Results come back in the order of the items whatever the number of workers, so the same inputs
give the same numbers with one process or many. An interrupt (Ctrl-C, or SIGTERM turned into one by
the CLI) drops the queued items and kills the running ones at once.
"""

import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import TypeVar

from twin.errors import YumiCellError

Item = TypeVar("Item")
Result = TypeVar("Result")


class Progress:
    """`label: done/total unit done` rewritten in place on stderr; a newline when complete."""

    def __init__(self, label: str, total: int, unit: str) -> None:
        self.label, self.total, self.unit, self.done = label, total, unit, 0
        self._show()

    def _show(self) -> None:
        end = "\n" if self.done == self.total else ""
        print(f"\r{self.label}: {self.done}/{self.total} {self.unit} done", end=end, file=sys.stderr,
              flush=True)

    def advance(self) -> None:
        self.done += 1
        self._show()

    def close(self) -> None:
        """End an unfinished progress line, so that a message that follows starts afresh."""
        if self.done < self.total:
            print(file=sys.stderr)


def _start_worker(initializer: Callable[..., None] | None, initargs: tuple) -> None:
    """Ctrl-C reaches the whole process group, but the main process decides; SIGTERM kills (a fork
    inherits the main process's handler, which would only raise)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if initializer is not None:
        initializer(*initargs)


@contextmanager
def _worker_pool(workers: int, initializer: Callable[..., None] | None,
                 initargs: tuple) -> Iterator[ProcessPoolExecutor]:
    """A process pool that, on any exception (an interrupt included), drops the queued items and
    kills the running ones at once, instead of waiting for every remaining one."""
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_start_worker, initargs=(initializer, initargs))
    try:
        yield pool
    except BaseException:
        # ProcessPoolExecutor has no public way to stop its workers before Python 3.14.
        processes = list((pool._processes or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join()
        raise
    pool.shutdown()


def parallel_map(function: Callable[[Item], Result], items: Iterable[Item], jobs: int, label: str,
                 unit: str, initializer: Callable[..., None] | None = None,
                 initargs: tuple = ()) -> list[Result]:
    """`function` of every item over at most `jobs` processes (no more than the items or the CPUs:
    more would only compete), in this process when that is one; `initializer(*initargs)` first in
    each process."""
    items = list(items)
    workers = min(jobs, len(items), os.cpu_count() or 1)
    progress = Progress(label, len(items), unit)
    results: dict[int, Result] = {}
    try:
        if workers <= 1:
            if initializer is not None:
                initializer(*initargs)
            for index, item in enumerate(items):
                results[index] = function(item)
                progress.advance()
        else:
            with _worker_pool(workers, initializer, initargs) as pool:
                try:
                    futures = {pool.submit(function, item): index for index, item in enumerate(items)}
                except OSError as error:  # fork refused: a process limit, or no memory
                    raise YumiCellError(f"could not start {workers} worker processes "
                                        f"({error.strerror or error}): lower --jobs") from None
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    progress.advance()
    finally:
        progress.close()
    return [results[index] for index in range(len(items))]
