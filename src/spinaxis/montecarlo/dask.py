"""Run a Monte Carlo study on a ``dask.distributed`` cluster.

The chunks of :mod:`spinaxis.montecarlo` become Dask tasks: each task is
:func:`spinaxis.montecarlo.run_chunk` (or :func:`~spinaxis.montecarlo.truth_case`
for the spot-check) on the small, picklable :class:`~spinaxis.montecarlo.Plan`.
The chunk streams are fixed by ``(seed, chunk_cases, chunk index)``, and the
results are put back in case order before the statistics are computed, so a
cluster gives exactly the statistics of the in-process run.

Three ways to get a :class:`DaskExecutor`, each given to
``spinaxis.montecarlo.run(..., executor=...)``:

* ``DaskExecutor.local(W)``: a :class:`distributed.LocalCluster` of ``W``
  worker processes (one thread each), started now and closed with the
  executor;
* ``DaskExecutor.connect("tcp://host:port")``: an existing scheduler; its
  workers must import the same spinaxis version (``pip install spinaxis``
  on each node); the connection is closed with the executor;
* ``DaskExecutor(client)``: an existing :class:`distributed.Client`, left
  open.

Use it as a context manager (``with DaskExecutor.local(2) as executor:``)
so that what it started is closed.

Faults
------
* **A worker dies** (killed, out of memory): the scheduler runs its tasks
  again on the workers left or on the one the nanny restarts.  A chunk's
  draws depend only on its index (:mod:`spinaxis.montecarlo.sampling`), so a
  chunk run twice gives the same numbers and the statistics stay those of
  the in-process run.  The plan every task reads is itself a task
  (:func:`shared`), not scattered data: the scheduler can compute it again
  when the only worker that held it dies, where scattered data would be
  lost for good.  A task whose workers die
  ``distributed.scheduler.allowed-failures`` times (3) ends the run with a
  :class:`ClusterError`.
* **The scheduler is lost** (unreachable, or gone during the run): a
  :class:`ClusterError` naming the address, exit status 1 on the command
  line.  Nothing is written: the files are written only after the run.

``dask`` is imported only here, and only when a cluster is asked for.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from ..errors import SpinaxisError

__all__ = ["ClusterError", "DaskExecutor", "local_cluster", "shared", "worker_environment", "CONNECT_TIMEOUT_S"]

#: Seconds to wait for an external scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0


class ClusterError(SpinaxisError):
    """The cluster failed under a run: its scheduler was lost or unreachable, or
    a task's workers kept dying.

    Not bad input: the command line reports it in one line with exit status
    :attr:`exit_code` (1).
    """

    #: Exit status of the command line.
    exit_code = 1


def shared(value: Any) -> Any:
    """The value itself: the task that holds an argument shared by every task of a map.

    As a task (not scattered data) the value can be computed again by the
    scheduler when every worker that held it has died.

    Parameters
    ----------
    value : object
        Picklable value, e.g. a :class:`~spinaxis.montecarlo.Plan`.

    Returns
    -------
    object
        ``value``.
    """
    return value


def _lost(exc: BaseException) -> bool:
    """Whether ``exc`` comes from the cluster (a lost scheduler or dead workers)
    rather than from the task's own code."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    return isinstance(exc, (CancelledError, KilledWorker, CommClosedError))


class DaskExecutor:
    """Runs tasks on a ``dask.distributed`` client.

    Parameters
    ----------
    client : distributed.Client
        Connected client; left open by :meth:`close` unless the executor
        started it (:meth:`local`, :meth:`connect`).
    description : str, optional
        Shown in reports (default ``"dask client <scheduler address>"``).
    """

    def __init__(self, client: Any, description: str | None = None) -> None:
        self.client = client
        self.address = client.scheduler.address
        self.description = description or f"dask client {self.address}"
        self._owned = contextlib.ExitStack()

    @classmethod
    def local(cls, workers: int) -> DaskExecutor:
        """An executor on a new LocalCluster (:func:`local_cluster`), closed with it.

        Parameters
        ----------
        workers : int
            Number of single-threaded worker processes (>= 1).

        Returns
        -------
        DaskExecutor

        Raises
        ------
        SpinaxisError
            If ``workers`` is not a positive integer.
        """
        from distributed import Client

        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise SpinaxisError(f"workers: must be an integer >= 1, got {workers!r}")
        with contextlib.ExitStack() as stack:
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster))
            executor = cls(client, f"LocalCluster({workers} workers)")
            executor._owned = stack.pop_all()
        return executor

    @classmethod
    def connect(cls, scheduler: str) -> DaskExecutor:
        """An executor on a running scheduler; the connection closes with it.

        Parameters
        ----------
        scheduler : str
            Address, ``tcp://host:port``.

        Returns
        -------
        DaskExecutor

        Raises
        ------
        SpinaxisError
            If the address is empty or malformed.
        ClusterError
            If the scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S`.
        """
        from distributed import Client

        if not isinstance(scheduler, str) or not scheduler:
            raise SpinaxisError(f"scheduler: must be an address such as tcp://host:8786, got {scheduler!r}")
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except ValueError as exc:
            raise SpinaxisError(f"scheduler: cannot connect to {scheduler} ({exc})") from None
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"scheduler: cannot connect to {scheduler} ({exc})") from None
        executor = cls(client, f"dask scheduler {scheduler}")
        executor._owned.callback(client.close)
        return executor

    def close(self) -> None:
        """Close the client and cluster this executor started (not a client it was given)."""
        self._owned.close()

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def map(self, func: Callable[..., Any], items: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """Submit ``func(*item)`` for every item and yield ``(position, result)``
        as tasks finish.

        Parameters
        ----------
        func : callable
            Task function, importable on the workers.
        items : sequence of tuple
            Positional arguments of each call.  A first argument shared by
            every item (the plan) is sent once, as the task :func:`shared`.

        Yields
        ------
        tuple of (int, object)
            The position of the item and its result, in completion order.

        Raises
        ------
        ClusterError
            If the scheduler is lost or a task's workers keep dying; the
            task's own errors are raised as they are.
        """
        from distributed import as_completed

        if not items:
            return
        first = items[0][0]
        if all(item[0] is first for item in items):
            # pure=False: a fresh key per call, so releasing an earlier map's
            # copy of the same plan cannot take this one away.
            held = self.client.submit(shared, first, pure=False)
            items = [(held, *item[1:]) for item in items]
        futures = [self.client.submit(func, *item, pure=False) for item in items]
        position = {future.key: k for k, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                try:
                    result = future.result()
                except Exception as exc:
                    if _lost(exc):
                        raise ClusterError(self._failure(exc)) from None
                    raise
                yield position[future.key], result
        finally:
            pending = [future for future in futures if not future.done()]
            if pending and self.client.status == "running":  # an error or an abandoned iteration
                self.client.cancel(pending)

    def _failure(self, exc: BaseException) -> str:
        """One line saying what the cluster did to the run."""
        from distributed import KilledWorker

        if isinstance(exc, KilledWorker):
            reason = " ".join(str(exc).split()) or type(exc).__name__
            return (
                f"workers: a task was lost with every worker that ran it ({reason}); check the workers' memory and logs"
            )
        return f"scheduler: lost the connection to {self.address} during the run; nothing was written"


def worker_environment() -> dict[str, Any]:
    """Environment of the LocalCluster's worker processes.

    Dask's default (``distributed.nanny.pre-spawn-environ``) without
    ``MALLOC_TRIM_THRESHOLD_``.  Setting that variable turns off glibc's
    adaptive mmap threshold, so every numpy temporary above 128 kB of a
    closed-form chunk is mapped and unmapped afresh, and a chunk runs much
    slower on a worker than in the client process (docs/benchmarks.md, "The
    Monte Carlo").  The thread limits (``OMP_NUM_THREADS`` ...)
    are kept.

    Returns
    -------
    dict
        Variable name -> value.
    """
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return environ


@contextlib.contextmanager
def local_cluster(workers: int) -> Iterator[Any]:
    """A :class:`distributed.LocalCluster` of ``workers`` single-threaded
    worker processes, without dashboard, closed on exit.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).

    Yields
    ------
    distributed.LocalCluster
    """
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.nanny.pre-spawn-environ": worker_environment()}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster:
        yield cluster
