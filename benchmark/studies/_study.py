"""What the study scripts share: writing their rows as a CSV in ``results/``."""

from __future__ import annotations

import csv
import os

from jdr._io import atomic_path

__all__ = ["write_rows"]


def write_rows(path: str | os.PathLike, rows: list[dict]) -> None:
    """``rows`` as a CSV (columns: the first row's keys), written to a temporary name and renamed."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
