"""Time and peak memory of the commands on a bench CSV of training scale (issue 46, item 12).

A CSV of ``--rows`` rows (500,000 by default) is made from one real bench run on a
small synthetic dataset (``tests/conftest.py``'s: two scenes of two 64 px pairs):
its rows repeated with new seeds (the seed is part of a row's key), so the file is
what ``jdr bench`` would have written over that many runs. Then each command runs
as a whole process, its wall seconds and its own peak resident memory (``wait4``)
recorded: ``jdr bench`` writing one row to a new file (the baseline: what a run costs
whatever the file), then adding one row (a new seed) to the file as written (its
index is not cached: the rows are read and checked), then another (the index the
first run kept: :mod:`benchmark._index_cache`), ``jdr leaderboard``, ``jdr cite``
and ``jdr report`` of the file. A cache folder of its own (``JDR_CACHE_DIR``).

Usage::

    python -m benchmark.studies.huge_csv --rows 500000 --out results/huge_csv.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _jdr() -> str:
    return str(Path(sys.executable).with_name("jdr"))


def make_csv(data: Path, path: Path, rows: int) -> int:
    """A bench CSV of about ``rows`` rows of ``data``: one run's rows, repeated with new seeds."""
    subprocess.run([_jdr(), "bench", "--data", str(data), "--methods", "bilinear,hql", "--sigmas", "0,10",
                    "--quiet", "--out", str(path)], check=True, cwd=REPO)
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        header, template = reader.fieldnames, list(reader)
    written = 0
    with open(path, "a", newline="") as handle:
        writer = csv.DictWriter(handle, header, lineterminator="\n")
        seed = 1
        while written + len(template) < rows:
            writer.writerows({**row, "seed": str(seed)} for row in template)
            written += len(template)
            seed += 1
    return written + len(template)


def main(argv=None) -> int:
    """Make the CSV, time the four commands on it, write the rows."""
    sys.path.insert(0, str(REPO / "tests"))
    from conftest import make_tiny_dataset

    from benchmark.studies._study import run_measured, write_rows

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=500_000)
    parser.add_argument("--out", default="results/huge_csv.csv")
    args = parser.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        data = make_tiny_dataset(scratch / "data")
        huge = scratch / "huge.csv"
        rows = make_csv(data, huge, args.rows)
        size_mb = huge.stat().st_size / 2**20
        os.environ["JDR_CACHE_DIR"] = str(scratch / "cache")
        one_more = [_jdr(), "bench", "--data", str(data), "--methods", "bilinear", "--sigmas", "5", "--scenes",
                    "smooth", "--frames", "1", "--quiet", "--out", str(huge)]
        commands = {
            "bench (one row, a new file: the baseline)": one_more[:-1] + [str(scratch / "new.csv"), "--seed", "0"],
            "bench (one row more)": one_more + ["--seed", "0"],
            "bench (one row more, indexed)": one_more + ["--seed", "100000000"],
            "leaderboard": [_jdr(), "leaderboard", str(huge), "--out", str(scratch / "board.md")],
            "cite": [_jdr(), "cite", str(huge), "--out", str(scratch / "cite.bib")],
            "report": [_jdr(), "report", str(huge), "--out", str(scratch / "report")],
        }
        for name, command in commands.items():
            seconds, peak, code = run_measured(command, REPO)
            results.append(dict(command=name, rows=rows, csv_mb=round(size_mb, 1), seconds=round(seconds, 1),
                                peak_mb=round(peak), exit=code))
            print(results[-1], flush=True)
    write_rows(args.out, results)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
