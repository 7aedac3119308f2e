"""Independent runs (learning seeds, calibration runs, adaptation tests) over local worker
processes, or over a Ray cluster inside `on_ray(address)`, with a progress line on stderr: the one
executor of the project's sweeps.

Results come back in the order of the items whatever the number of workers or where they run, so
the same inputs give the same numbers with one process, many, or Ray. An interrupt (Ctrl-C, or
SIGTERM turned into one by the CLI) drops the queued items and kills the running ones at once.
"""

import argparse
import os
import signal
import socket
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any, TypeVar

from twin.errors import YumiCellError

# The most workers a sweep's --jobs may ask for. No more processes start than there are CPUs (or a
# Ray cluster's actors), so this only keeps the option a number a machine or a cluster could mean.
MAX_JOBS = 1024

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


# In a worker process: the user error its initializer raised, raised again by each of its items (from
# the initializer itself, the pool would only report a broken pool and the worker's traceback).
_initializer_error: list[YumiCellError] = []


def _start_worker(initializer: Callable[..., None] | None, initargs: tuple) -> None:
    """Ctrl-C reaches the whole process group, but the main process decides; SIGTERM kills (a fork
    inherits the main process's handler, which would only raise)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if initializer is not None:
        try:
            initializer(*initargs)
        except YumiCellError as error:
            _initializer_error.append(error)


def _run_item(function: Callable[[Item], Result], item: Item) -> Result:
    """`function(item)` in a worker process; its user errors reach the main process whole (they pickle)."""
    if _initializer_error:
        raise _initializer_error[0]
    return function(item)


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


def add_ray_argument(parser: argparse.ArgumentParser) -> None:
    """`--ray [ADDRESS]`: the command's runs on a Ray cluster (on a new local instance without ADDRESS)."""
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="run the runs on a Ray cluster (ray.init(address=ADDRESS)); without ADDRESS, on a "
                             "new local Ray instance (Ray is the `cluster` extra)")


RAY_CONNECT_TIMEOUT_S = 5.0
IGNORE_UNHANDLED_ERRORS = "RAY_IGNORE_UNHANDLED_ERRORS"
# Inside `on_ray`, the ray module under "ray": parallel_map sends its items there (empty: local processes).
_ray_cluster: dict[str, Any] = {}


@contextmanager
def on_ray(address: str | None) -> Iterator[None]:
    """Run every parallel_map of the block on a Ray cluster: `ray.init(address=address)`, a local
    instance when `address` is None. Ray is the optional `cluster` extra."""
    try:
        import ray
    except ImportError:
        raise YumiCellError("--ray needs Ray: python3 -m pip install -e '.[cluster]'") from None
    _refuse_unreachable(address)
    # The error that stops a parallel_map is raised there; Ray would also log those of the items
    # dropped with it.
    set_here = IGNORE_UNHANDLED_ERRORS not in os.environ
    os.environ.setdefault(IGNORE_UNHANDLED_ERRORS, "1")
    try:
        _init_ray(ray, address)
        _ray_cluster["ray"] = ray
        try:
            yield
        finally:
            _ray_cluster.clear()
            ray.shutdown()
    finally:
        if set_here:
            os.environ.pop(IGNORE_UNHANDLED_ERRORS, None)


def _init_ray(ray: Any, address: str | None) -> None:
    """`ray.init`, the caller's handling of SIGINT and SIGTERM kept. Ray puts its own in (SIGTERM:
    sys.exit(15), after its core worker's crash dump): the caller's are put back, and a SIGTERM
    that Ray's caught during the init is handed to them. Nothing of a local instance outlives an
    init that fails or is interrupted."""
    previous = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    except BaseException as error:
        for signum, handler in previous.items():  # first: Ray's would exit in the middle of the shutdown
            signal.signal(signum, handler)
        ray.shutdown()
        if isinstance(error, SystemExit) and error.code == signal.SIGTERM:
            signal.raise_signal(signal.SIGTERM)
        if isinstance(error, (ConnectionError, RuntimeError, ValueError)):
            raise YumiCellError(f"--ray: cannot reach the Ray cluster at {address or 'a new local instance'} "
                                f"({str(error).splitlines()[0] if str(error) else type(error).__name__})") from None
        raise
    for signum, handler in previous.items():
        signal.signal(signum, handler)


def _refuse_unreachable(address: str | None) -> None:
    """A `host:port` (or `ray://host:port`) where nothing listens is refused at once: Ray itself
    retries for minutes before it gives up."""
    if not address or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not port.isdigit():
        raise YumiCellError(f"--ray: expected an address like host:port or ray://host:port, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as error:
        raise YumiCellError(f"--ray: cannot reach the Ray cluster at {address} "
                            f"({error.strerror or error})") from None


class _RayWorker:
    """One Ray actor: the initializer once, then items one at a time (a calibration keeps its cell)."""

    def __init__(self, function: Callable, initializer: Callable[..., None] | None, initargs: tuple) -> None:
        self.function = function
        # A user error of the initializer is raised by each item: from here, Ray would report the
        # actor's death instead.
        self.initializer_error: YumiCellError | None = None
        if initializer is not None:
            try:
                initializer(*initargs)
            except YumiCellError as error:
                self.initializer_error = error

    def run(self, item: Any) -> Any:
        if self.initializer_error is not None:
            raise self.initializer_error
        return self.function(item)


def _ray_map(ray: Any, function: Callable[[Item], Result], items: list[Item], jobs: int, progress: Progress,
             initializer: Callable[..., None] | None, initargs: tuple) -> list[Result]:
    """The items over at most `jobs` Ray actors (no more than the cluster's CPUs), in order."""
    from ray.util import ActorPool

    workers = max(1, min(jobs, len(items), int(ray.cluster_resources().get("CPU", 1))))
    actor = ray.remote(num_cpus=1)(_RayWorker)
    actors = [actor.remote(function, initializer, initargs) for _ in range(workers)]
    results = []
    try:
        for result in ActorPool(actors).map(lambda worker, item: worker.run.remote(item), items):
            results.append(result)
            progress.advance()
    except ray.exceptions.RayTaskError as error:
        # Ray wraps a task's exception, its message the remote traceback: a user error is the user's one line.
        if isinstance(error.cause, YumiCellError):
            raise error.cause from None
        raise
    finally:
        # Stopped by an error, the actors would live (and hold their CPUs) as long as its traceback.
        for worker in actors:
            ray.kill(worker)
    return results


def parallel_map(function: Callable[[Item], Result], items: Iterable[Item], jobs: int, label: str,
                 unit: str, initializer: Callable[..., None] | None = None,
                 initargs: tuple = ()) -> list[Result]:
    """`function` of every item over at most `jobs` processes (no more than the items or the CPUs:
    more would only compete), in this process when that is one, or over Ray actors inside `on_ray`;
    `initializer(*initargs)` first in each process."""
    items = list(items)
    workers = min(jobs, len(items), os.cpu_count() or 1)
    progress = Progress(label, len(items), unit)
    results: dict[int, Result] = {}
    try:
        if "ray" in _ray_cluster:
            return _ray_map(_ray_cluster["ray"], function, items, jobs, progress, initializer, initargs)
        if workers <= 1:
            if initializer is not None:
                initializer(*initargs)
            for index, item in enumerate(items):
                results[index] = function(item)
                progress.advance()
        else:
            with _worker_pool(workers, initializer, initargs) as pool:
                try:
                    futures = {pool.submit(_run_item, function, item): index for index, item in enumerate(items)}
                except OSError as error:  # fork refused: a process limit, or no memory
                    raise YumiCellError(f"could not start {workers} worker processes "
                                        f"({error.strerror or error}): lower --jobs") from None
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    progress.advance()
    finally:
        progress.close()
    return [results[index] for index in range(len(items))]
