"""The first ``joint`` call of a fresh environment: how long, what it says, what the bench records (issue 45, item 4).

numba compiles the joint solver's kernels on their first call and keeps them in its on-disk cache.
Each measurement runs as a whole process with a cache folder of its own (``NUMBA_CACHE_DIR``),
on a 512 x 512 synthetic pair (``jdr.synthetic``, 180 deg) at sigma 15:

- ``rectify, cold cache``: ``jdr rectify --method joint`` with an empty cache (a new install);
- ``rectify, warm cache``: the same command again (every later process);
- ``bench first row`` / ``bench later rows``: ``jdr bench --methods joint`` of four rows on a
  dataset of those pairs with an empty cache: the ``seconds`` it records for its first row and
  the median of the others (a row's time must be its solve, not the compile).

Each line records the wall seconds and whether the command said on stderr that it compiles.
For another revision, run this file with ``PYTHONPATH=OTHER`` from a folder that is no checkout
(``cd /tmp``): the bench's worker processes start with the working folder first on their path.

Usage::

    python -m benchmark.studies.first_joint --out results/first_joint.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _jdr() -> str:
    return str(Path(sys.executable).with_name("jdr"))


def _timed(command: list[str], cache: Path) -> tuple[float, str]:
    """Wall seconds and standard error of ``command`` run with numba's cache in ``cache``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, done.stderr


def _dataset(root: Path, size: int) -> tuple[Path, Path]:
    """Two scenes of two pairs at ``size`` px in the layout ``jdr render`` writes, and one mosaic at sigma 15."""
    from dataclasses import replace

    from jdr import write_image
    from jdr.cfa import mosaic
    from jdr.maps import write_map
    from jdr.noise import awgn
    from jdr.synthetic import synthetic_pair

    rmap = None
    for scene, textures in {"a": ("astronaut", "coffee"), "b": ("chelsea", "rocket")}.items():
        for index, texture in enumerate(textures, start=1):
            fisheye, pinhole, rmap = synthetic_pair(size, 180.0, texture_name=texture)
            write_image(root / scene / "fisheye" / f"{index:04d}.png", fisheye)
            write_image(root / scene / "perspective" / f"{index:04d}.png", pinhole)
    write_map(root / "calibration.h5", rmap, replace(rmap, kind="calibrated"))
    bayer = awgn(mosaic(fisheye, "RGGB"), 15.0, seed=0)
    write_image(root / "bayer.png", bayer)
    return root / "bayer.png", root / "calibration.h5"


def main(argv=None) -> int:
    """Time the four measurements; write them."""
    from benchmark.bench import read_results
    from benchmark.studies._study import write_rows

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--out", default="results/first_joint.csv")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        bayer, rmap = _dataset(scratch / "data", args.size)
        rectify = [_jdr(), "rectify", str(bayer), "--map", str(rmap), "--method", "joint", "--sigma", "15",
                   "--out", str(scratch / "out.png")]
        for name in ("rectify, cold cache", "rectify, warm cache"):
            seconds, said = _timed(rectify, scratch / "cache-rectify")
            rows.append(dict(measurement=name, seconds=round(seconds, 2), said_compiling="compil" in said.lower()))
            print(rows[-1], flush=True)
        out = scratch / "bench.csv"
        seconds, said = _timed([_jdr(), "bench", "--data", str(scratch / "data"), "--methods", "joint", "--sigmas",
                                "15", "--quiet", "--out", str(out)], scratch / "cache-bench")
        with open(out, newline="") as handle:
            times = [float(r["seconds"]) for r in csv.DictReader(handle)]
        assert len(times) == len(read_results(out)) == 4
        rows.append(dict(measurement="bench first row", seconds=round(times[0], 2), said_compiling="compil" in
                         said.lower()))
        rows.append(dict(measurement="bench later rows (median)", seconds=round(statistics.median(times[1:]), 2),
                         said_compiling=""))
        rows.append(dict(measurement="bench whole run", seconds=round(seconds, 2), said_compiling=""))
        for row in rows[-3:]:
            print(row, flush=True)
    write_rows(args.out, rows)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
