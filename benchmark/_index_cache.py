"""The index of a checked bench CSV, kept between runs: an append costs what it adds.

``jdr bench`` must know every stored row's key (to skip it) and producer (to refuse a stale
one) before it appends. Reading and checking a 500,000-row file for that takes seconds; the
index of :func:`benchmark._results.inspect_results` (keys, producers, the datasets seen) is
kept in the user's cache folder (``$XDG_CACHE_HOME/jdr/bench-index``, else
``~/.cache/jdr/bench-index``; ``JDR_CACHE_DIR`` overrides it), one file per CSV path, tagged
with the file's size and SHA-256 as they were when the index was last true: any change to the
file, a single byte, and it is read and checked again (hashing is one pass at the disk's
speed, about 0.2 s for 137 MB; reading and checking the rows takes 50 times that). Only a
file that ends with a whole line (no torn or unterminated tail) is indexed.

The leaderboard, ``jdr cite`` and ``jdr report`` keep the file's checked rows the same way,
as the compact table they build from it (``kind="table"``).

A cache that cannot be read or written is no error: the file is then read as before.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path

__all__ = ["cache_folder", "load", "store", "stamp"]

#: Bumped whenever what is stored changes.
_FORMAT = 1


def cache_folder() -> Path:
    """Where the indexes live."""
    if os.environ.get("JDR_CACHE_DIR"):
        return Path(os.environ["JDR_CACHE_DIR"]) / "bench-index"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jdr" / "bench-index"


def _entry(path: Path, kind: str) -> Path:
    name = hashlib.sha256(str(Path(path).resolve()).encode()).hexdigest()[:32]
    return cache_folder() / f"{name}.{kind}.pickle"


def _versions() -> dict:
    """What a stored entry depends on besides the file: this format, jdr's version and the pandas of a table."""
    import importlib.metadata

    import jdr

    try:
        pandas = importlib.metadata.version("pandas")
    except importlib.metadata.PackageNotFoundError:
        pandas = ""
    return dict(format=_FORMAT, jdr=jdr.__version__, pandas=pandas)


def stamp(fd_or_path) -> tuple[int, str]:
    """The file's size and SHA-256 (an open descriptor's, or a path's): what an index is valid for."""
    if isinstance(fd_or_path, int):
        handle = os.fdopen(os.dup(fd_or_path), "rb")
        handle.seek(0)
    else:
        handle = open(fd_or_path, "rb")
    with handle:
        digest = hashlib.file_digest(handle, "sha256").hexdigest()
        return handle.tell(), digest


def load(path: Path, current: tuple, kind: str = "index") -> dict | None:
    """The stored ``kind`` of ``path`` if it was made for the file as it is now (``current`` :func:`stamp`)."""
    try:
        with open(_entry(path, kind), "rb") as handle:
            index = pickle.load(handle)
    except Exception:  # missing, unreadable, torn or of another Python: read the CSV instead
        return None
    if not (isinstance(index, dict) and index.get("stamp") == current and index.get("versions") == _versions()
            and index.get("path") == str(Path(path).resolve())):
        return None
    return index


def store(path: Path, current: tuple, index: dict, kind: str = "index") -> None:
    """Keep ``index`` (a dict) for ``path`` as it is now (temporary file + rename); a failure is ignored."""
    entry = _entry(path, kind)
    handle = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("wb", dir=entry.parent, prefix=".", suffix=".tmp", delete=False) as handle:
            pickle.dump(dict(index, versions=_versions(), stamp=current, path=str(Path(path).resolve())), handle,
                        protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(handle.name, entry)
    except Exception:
        if handle is not None:
            try:
                os.unlink(handle.name)
            except OSError:
                pass
