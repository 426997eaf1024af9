"""No orphan processes: a child ends when its parent is gone.

Used by :mod:`jdr.cluster` and its Dask worker plugin, :mod:`jdr._cluster_plugin`.
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["watch_parent", "end_with_parent"]


def watch_parent() -> None:
    """End this process when its parent is gone (a killed client or worker leaves no orphan)."""
    parent = os.getppid()
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def end_with_parent() -> threading.Thread:
    """Start :func:`watch_parent` in a daemon thread."""
    thread = threading.Thread(target=watch_parent, name="jdr-parent-watch", daemon=True)
    thread.start()
    return thread
