"""Where a sweep's tasks run: existing engines only, no scheduler of our own.

* :class:`LocalEngine`: ``concurrent.futures.ProcessPoolExecutor`` with N
  worker processes (forkserver where available, else spawn; each worker warms
  up once: imports and numba's cached kernels). The workers exit within
  moments of the main process's death, even by SIGKILL
  (:func:`afcontrol.sweep.worker.exit_with_parent`).
* :class:`DaskEngine`: a running Dask distributed cluster,
  ``distributed.Client(address)`` + ``client.submit`` / ``as_completed``.

Both yield ``(task index, result)`` as tasks finish, in completion order.
"""

from __future__ import annotations

import logging
import os
import time

from afcontrol.errors import ConfigError, SimulationError


class LocalEngine:
    """Local worker processes.

    The constructor returns once every worker has started and warmed up, so
    the time of :meth:`run` is simulation time.

    Args:
        workers: Number of processes (default: all cores).
        warm: Optional payload each worker simulates briefly at start-up
            (:func:`afcontrol.sweep.worker.warm_up`).
        timeout: Seconds to wait for the workers to start.
    """

    def __init__(self, workers: int | None = None, warm: dict | None = None, timeout: float = 300.0):
        import concurrent.futures as cf
        import multiprocessing as mp
        import queue

        from afcontrol.sweep.worker import idle, warm_up

        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ConfigError(f"--workers must be an integer >= 1, got {workers!r}")
        self.workers = workers or os.cpu_count() or 1
        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        ready = ctx.Queue()
        # the workers end when this process does, even on SIGKILL: they wait for EOF on this pipe
        parent_r, self._alive = ctx.Pipe(duplex=False)
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=warm_up,
                                            initargs=(warm, ready, parent_r))
        self.description = f"{self.workers} local worker process{'es' if self.workers != 1 else ''}"
        # the pool starts a process per submission, up to max_workers; each reports once warmed up
        probes = [self._pool.submit(idle) for _ in range(self.workers)]
        started, deadline = 0, time.monotonic() + timeout
        while started < self.workers:
            try:
                ready.get(timeout=0.2)
                started += 1
                continue
            except queue.Empty:
                pass
            failed = [f for f in probes if f.done() and f.exception() is not None]
            if failed or time.monotonic() > deadline:
                self._pool.shutdown(wait=False, cancel_futures=True)
                why = f": {type(failed[0].exception()).__name__}: {failed[0].exception()}" if failed else \
                    f" within {timeout:g} s"
                raise SimulationError(f"the {self.description} did not start{why}") from None

    def run(self, fn, tasks):
        """Submit ``fn(*args)`` for each args tuple; yield (index, result) as they finish."""
        import concurrent.futures as cf

        futures = {self._pool.submit(fn, *args): i for i, args in enumerate(tasks)}
        self._futures = list(futures)
        for fut in cf.as_completed(futures):
            yield futures[fut], fut.result()

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down; ``cancel``: drop the tasks not started yet and do not wait for the running ones.

        Running workers still end when this process does (they wait for EOF on :attr:`_alive`).
        """
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        if not cancel:
            self._alive.close()


class _OneLine(logging.Filter):
    """Log records without their traceback: an exception becomes ``<Type>: <message>`` on the record's line."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info:
            etype, value = record.exc_info[0], record.exc_info[1]
            if etype is not None and not str(record.getMessage()).strip():
                record.msg, record.args = f"{etype.__name__}: {value}", ()
        record.exc_info = record.exc_text = record.stack_info = None
        return True


def one_line_dask_logs() -> None:
    """Make Dask's log lines one line each: no traceback (losing the scheduler logs two before our message).

    Installs :class:`_OneLine` on the handlers of the ``distributed`` logger and of the root logger (once).
    """
    for logger in (logging.getLogger("distributed"), logging.getLogger()):
        for handler in logger.handlers:
            if not any(isinstance(f, _OneLine) for f in handler.filters):
                handler.addFilter(_OneLine())


class DaskEngine:
    """An existing Dask distributed cluster.

    Args:
        address: Scheduler address, e.g. ``tcp://127.0.0.1:8786``.
        warm: Optional payload every worker simulates briefly first
            (:func:`afcontrol.sweep.worker.warm_up`, through ``client.run``).
        timeout: Seconds to wait for the connection.
    """

    def __init__(self, address: str, warm: dict | None = None, timeout: float = 20.0, plugins=()):
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler needs dask.distributed: pip install 'afcontrol[sweep]'") from None
        one_line_dask_logs()
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        self.workers = len(self.client.scheduler_info().get("workers", {}))
        if plugins:  # every worker, including those that join later, imports the same controller plugins
            from afcontrol.sweep.dask_plugin import PluginLoader

            self.client.register_plugin(PluginLoader(list(plugins)), name="afcontrol-controller-plugins")
        if warm is not None:
            from afcontrol.sweep.worker import warm_up

            self.client.run(warm_up, warm)
        self.description = f"the Dask cluster at {address} ({self.workers} workers)"
        self._futures = []

    def run(self, fn, tasks):
        """Submit ``fn(*args)`` for each args tuple; yield (index, result) as they finish."""
        from distributed import as_completed

        futures = [self.client.submit(fn, *args, pure=False) for args in tasks]
        self._futures = futures
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            yield index[fut.key], fut.result()

    def close(self, cancel: bool = False) -> None:
        """Disconnect (``cancel``: cancel the unfinished tasks first). The cluster keeps running."""
        if cancel and self._futures:
            self.client.cancel(self._futures)
        self.client.close()

