"""Work split into contiguous parts, one a thread, for native code that releases the GIL (OpenCV, NumPy)."""

from __future__ import annotations

import numpy as np

__all__ = ["in_parts"]


def in_parts(function, size: int, count: int) -> list:
    """``[function(start, stop), ...]`` over ``count`` contiguous parts of ``range(size)``, each in its own thread.

    One part (``count <= 1``) runs here, without a thread.
    """
    bounds = np.linspace(0, size, max(1, count) + 1).astype(int)
    if len(bounds) == 2:
        return [function(0, size)]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(bounds) - 1) as pool:
        return list(pool.map(function, bounds[:-1], bounds[1:]))
