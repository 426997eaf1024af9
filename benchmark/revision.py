"""Which code made a number: the git revision of the code that computes results.

A row records :func:`git_revision` (``+dirty`` when that code has uncommitted
changes); the release asks :func:`code_changed` whether a done step's revision
still has today's code. Only :data:`CODE_PATHSPEC` counts: results, docs, tests
and the release's own driver may change without changing a number.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

__all__ = ["CODE_PATHS", "NOT_CODE", "CODE_PATHSPEC", "git_revision", "code_changed"]

ROOT = Path(__file__).resolve().parent.parent
#: The parts of the source tree that compute a row's numbers.
CODE_PATHS = ("jdr", "datagen", "benchmark", "blender_scenes", "pyproject.toml")
#: Files under them that compute no number: the release's driver only runs the commands it records, and
#: its per-step code rule only decides what runs.
NOT_CODE = ("benchmark/release.py", "benchmark/_release_code.py")
#: :data:`CODE_PATHS` less :data:`NOT_CODE`, as a git pathspec.
CODE_PATHSPEC = (*CODE_PATHS, *(f":(exclude){path}" for path in NOT_CODE))


def git_revision() -> str:
    """The source tree's short git revision, ``+dirty`` with uncommitted changes to :data:`CODE_PATHSPEC`.

    ``unknown`` outside a git checkout.
    """
    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=10", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no", "--",
                                *CODE_PATHSPEC], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


@functools.lru_cache(maxsize=None)  # one git diff per revision, however many files name it
def code_changed(rev: str) -> bool | None:
    """Whether the code that computes results differs between ``rev`` and the working tree (None: unknown)."""
    rev = rev.removesuffix("+dirty")
    if not rev or rev == "unknown":
        return None
    try:
        result = subprocess.run(["git", "-C", str(ROOT), "diff", "--quiet", rev, "--", *CODE_PATHSPEC],
                                capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return {0: False, 1: True}.get(result.returncode)
