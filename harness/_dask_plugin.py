"""The Dask worker plugin of the harness (its own module: ``distributed`` is imported only when a
cluster is used)."""
from distributed import WorkerPlugin

from .jobs import single_threaded


class SingleThreadedWorker(WorkerPlugin):
    """One BLAS thread in every worker process, also in those that join (or are restarted)
    later: each Dask worker thread is one of the cores already (see jobs.single_threaded)."""
    name = "ski-fmu-single-threaded"

    def setup(self, worker):
        single_threaded(worker=True)
