"""What the study scripts share.

Writing their rows as a CSV in ``results/``, each row stamped with what made it (the jdr version, git revision and
software environment, as bench rows are).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import time

from jdr.files import atomic_path

__all__ = ["write_rows", "run_measured", "seconds_of", "median_seconds", "STAMP_COLUMNS"]

#: The columns every study row ends with: what made it. ``env_id`` is spelled out in the
#: sidecar ``NAME.env.json`` (the bench's format, :func:`benchmark.bench.read_environments`).
STAMP_COLUMNS = ("jdr_version", "git_rev", "env_id")


def write_rows(path: str | os.PathLike, rows, *, float_format: str | None = None) -> None:
    """Write ``rows`` (a list of dicts, or a DataFrame) as a CSV, and its environment sidecar.

    The columns are the first row's keys, then :data:`STAMP_COLUMNS`; each file is written to a temporary name
    and renamed.
    """
    import jdr
    from benchmark._results import environment_path
    from benchmark._specs import git_revision
    from jdr.environment import ENV_FORMAT, capture, environment_id

    environment = capture()
    stamp = dict(jdr_version=jdr.__version__, git_rev=git_revision(), env_id=environment_id(environment))
    with atomic_path(environment_path(path)) as tmp:
        tmp.write_text(json.dumps({"format": ENV_FORMAT, "environments": {stamp["env_id"]: environment}},
                                  indent=1, sort_keys=True) + "\n")
    if hasattr(rows, "to_csv"):  # a DataFrame
        table = rows.drop(columns=[c for c in STAMP_COLUMNS if c in rows.columns]).assign(**stamp)
        with atomic_path(path) as tmp:
            table.to_csv(tmp, index=False, float_format=float_format)
        return
    fields = [k for k in rows[0] if k not in STAMP_COLUMNS] + list(STAMP_COLUMNS)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows({**row, **stamp} for row in rows)


def run_measured(command: list[str], cwd) -> tuple[float, float, int]:
    """Run ``command`` as a whole process: its wall seconds, its own peak resident MB (``wait4``), its exit status.

    Its standard output is dropped; its standard error goes where this process's does.
    """
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    return seconds, usage.ru_maxrss / 1024, process.returncode


def seconds_of(run) -> float:
    """The wall seconds of one call of ``run``."""
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def median_seconds(run, repeats: int, long_s: float = float("inf")) -> tuple[float, int]:
    """The median wall seconds of ``repeats`` calls of ``run`` and how many ran (one when the first passed ``long_s``)."""
    import numpy as np

    times = [seconds_of(run)]
    while len(times) < repeats and times[0] <= long_s:
        times.append(seconds_of(run))
    return float(np.median(times)), len(times)
