"""Where a sweep's work units run: in this process, a local process pool, or a dask cluster.

`vlctrl.studies.sweep.run_many` cuts a sweep into units (batches of scenarios) and
hands them to an executor, which calls one picklable function on each unit
and yields the results as units finish. Executors decide only where a unit
runs, never what it computes, so a sweep gives the same numbers under each.

- ``local``: a process pool on this machine (in this process for one worker);
- ``dask``: a dask.distributed cluster. Without a scheduler address it starts
  a local cluster of ``workers`` single-threaded worker processes (what the
  tests use); with one (``VLCTRL_DASK_SCHEDULER=tcp://host:8786``) it sends
  the units to that cluster's workers, on any machines that have vlctrl
  installed. Install it with the ``dask`` extra: ``pip install 'vlctrl[dask]'``.

dask.distributed rather than ray: the work is coarse, independent,
CPU-bound units whose inputs (scenarios) and outputs (metrics records) are
a few kilobytes, so a plain task scheduler is all it needs. dask.distributed
is pure Python (no binary runtime, object store or per-node daemons to
install and keep running), starts a local cluster in a couple of seconds,
which keeps the tests' 2-worker cluster cheap, and joins an existing
cluster by its scheduler's address; ray would bring all of those for
features (shared-memory objects, actors, GPUs) a sweep does not use.

Each worker process imports `vlctrl.sim.batch`, which loads libmujoco for the
compiled loop (`vlctrl.sim.compiled`) and finds numba's on-disk cache next to
the installed package (or compiles once into it).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, Protocol, TypeVar

from vlctrl.errors import ConfigError

__all__ = [
    "DASK_SCHEDULER_ENV",
    "EXECUTOR_NAMES",
    "Executor",
    "check_executor",
    "open_executor",
]

EXECUTOR_NAMES = ("local", "dask")
DASK_SCHEDULER_ENV = "VLCTRL_DASK_SCHEDULER"

Unit = TypeVar("Unit")
Result = TypeVar("Result")


class Executor(Protocol):
    """Runs ``fn`` on every unit, yielding ``(index, result)`` as each finishes.

    Attributes:
        slots: How many units it runs at once (for cutting a sweep into units).
    """

    slots: int

    def map_unordered(
        self, fn: Callable[[Unit], Result], units: Sequence[Unit]
    ) -> Iterator[tuple[int, Result]]:
        """Call ``fn(units[i])`` for every i, in any order, yielding ``(i, result)``."""
        ...


class _Inline:
    """One unit after the other, in this process."""

    slots = 1

    def map_unordered(
        self, fn: Callable[[Unit], Result], units: Sequence[Unit]
    ) -> Iterator[tuple[int, Result]]:
        for index, unit in enumerate(units):
            yield index, fn(unit)


class _ProcessPool:
    """A `concurrent.futures` process pool on this machine."""

    def __init__(self, pool: ProcessPoolExecutor, slots: int) -> None:
        self.pool = pool
        self.slots = slots

    def map_unordered(
        self, fn: Callable[[Unit], Result], units: Sequence[Unit]
    ) -> Iterator[tuple[int, Result]]:
        futures: dict[Future[Result], int] = {
            self.pool.submit(fn, unit): index for index, unit in enumerate(units)
        }
        for future in as_completed(futures):
            yield futures[future], future.result()


class _Dask:
    """A dask.distributed client: each unit one task, on whichever worker is free."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.slots = max(1, sum(client.nthreads().values()))

    def map_unordered(
        self, fn: Callable[[Unit], Result], units: Sequence[Unit]
    ) -> Iterator[tuple[int, Result]]:
        from distributed import as_completed as dask_as_completed

        futures = [self.client.submit(fn, unit, pure=False) for unit in units]
        index = {future.key: i for i, future in enumerate(futures)}
        for future, result in dask_as_completed(futures, with_results=True):
            yield index[future.key], result


def check_executor(name: str, workers: int | None = None) -> None:
    """ConfigError for an unknown executor name or a worker count below 1."""
    if name not in EXECUTOR_NAMES:
        raise ConfigError(f"unknown executor {name!r} (valid: {', '.join(EXECUTOR_NAMES)})")
    if workers is not None and workers < 1:
        raise ConfigError(f"workers must be at least 1, got {workers}")


@contextlib.contextmanager
def open_executor(
    name: str, workers: int | None = None, *, tasks: int | None = None
) -> Iterator[Executor]:
    """The executor ``name`` with ``workers`` processes (default: the CPU count), closed on exit.

    ``tasks``, if given, is how many scenarios will run: the local pool starts
    no more processes than that, and none for one.

    Raises:
        ConfigError: for an unknown name, a worker count below 1, or the dask
            executor without dask.distributed installed.
    """
    check_executor(name, workers)
    count = workers or os.cpu_count() or 1
    if name == "local":
        count = min(count, max(1, tasks)) if tasks is not None else count
        if count == 1:
            yield _Inline()
            return
        with ProcessPoolExecutor(max_workers=count) as pool:
            yield _ProcessPool(pool, count)
        return
    with _dask_client(count) as client:
        yield _Dask(client)


@contextlib.contextmanager
def _dask_client(workers: int) -> Iterator[Any]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "the dask executor needs dask.distributed: pip install 'vlctrl[dask]'"
        ) from None
    address = os.environ.get(DASK_SCHEDULER_ENV, "")
    if address:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(
                f"cannot reach the dask scheduler {address} ({DASK_SCHEDULER_ENV}): {exc}"
            ) from None
        with client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client
