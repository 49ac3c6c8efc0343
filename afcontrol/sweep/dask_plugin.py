"""The Dask worker plugin that loads the user's controller plugins (imported only when a sweep runs on Dask)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class PluginLoader(WorkerPlugin):
    """Loads controller plugin specs (.py paths or module names) on every worker, including later ones.

    A file path must be readable on the worker (a local cluster reads the same file); each task also
    carries the specs and loads them if needed (:func:`afcontrol.sweep.worker.load_worker_plugins`).
    """

    def __init__(self, specs):
        self.specs = list(specs)

    def setup(self, worker=None):
        from afcontrol.controllers import load_plugins

        load_plugins(self.specs)
