"""The Dask worker plugin of ``--dask local:N`` (imports dask.distributed, so apart from :mod:`jdr.cluster`)."""

from distributed import WorkerPlugin

from ._orphans import end_with_parent

__all__ = ["EndWithParent"]


class EndWithParent(WorkerPlugin):
    """Each worker of a ``local:N`` cluster ends when the client process that started it does.

    A SIGKILLed ``jdr`` leaves no orphan workers.
    """

    def setup(self, worker):
        end_with_parent()
