"""Speed and memory of the joint solver (``jdr.rectify(..., method="joint")``).

Prints, for each input size, the median wall time of the fast solver over
``--repeats`` runs and its peak resident memory, and the ratio against the
literal per-patch reference implementation (:mod:`jdr.methods.lan2020_reference`)
run on the same inputs in the same process. Each size runs in a fresh child
process, so its peak memory (``ru_maxrss``) is its own; the baseline of an
interpreter that has imported jdr is printed beside it.

Usage::

    python -m benchmark.studies.speed_joint                       # 256 ... 4096 px, auto, local and thesis configs
    python -m benchmark.studies.speed_joint --sizes 512 --repeats 7
    python -m benchmark.studies.speed_joint --reference-sizes 64,128

The input is a textured plane rendered in code (:mod:`jdr.synthetic`), 180 deg
fisheye to 16 mm pinhole, RGGB, sigma = 15.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

CONFIGS = ("auto", "local", "thesis")


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _inputs(size: int, sigma: float):
    from jdr.cfa import mosaic
    from jdr.noise import awgn
    from jdr.synthetic import synthetic_pair

    fisheye, _, rmap = synthetic_pair(size, 180.0, texture_name="astronaut", supersample=4 if size <= 1024 else 1)
    return awgn(mosaic(fisheye), sigma, seed=0, image_id=f"speed/{size}"), rmap.map_x, rmap.map_y


def _child(size: int, config: str, repeats: int, sigma: float, reference: bool) -> dict:
    import jdr
    from jdr.methods.lan2020 import CONFIGS as NAMED, NOISE_AWARE
    from jdr.methods.lan2020_reference import reference_rectify

    warm = _inputs(64, sigma)
    jdr.rectify(*warm, method="joint", sigma=sigma, config=config)  # load or compile the kernels
    baseline = _peak_rss_mb()
    bayer, map_x, map_y = _inputs(size, sigma)
    times = []
    trace = []
    for _ in range(repeats):
        trace.clear()
        start = time.perf_counter()
        fast = jdr.rectify(bayer, map_x, map_y, method="joint", sigma=sigma, config=config, trace=trace)
        times.append(time.perf_counter() - start)
    row = dict(size=size, config=config, seconds=float(np.median(times)), runs=repeats, peak_mb=_peak_rss_mb(),
               baseline_mb=baseline, cg_iterations=sum(t["cg_iterations"] for t in trace))
    if reference:
        cfg = NOISE_AWARE[config](sigma) if config in NOISE_AWARE else NAMED[config]
        start = time.perf_counter()
        ref = reference_rectify(bayer, map_x, map_y, config=cfg, sigma=sigma)
        row["reference_seconds"] = time.perf_counter() - start
        row["max_abs_difference"] = float(np.abs(ref - fast).max())
        row["mean_abs_difference"] = float(np.abs(ref - fast).mean())
    return row


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256,512,1024,2048,4096")
    parser.add_argument("--reference-sizes", default="64,128", help="sizes at which the reference also runs")
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--repeats", type=int, default=5, help="runs per size (1 above 1024 px)")
    parser.add_argument("--sigma", type=float, default=15.0)
    parser.add_argument("--child", nargs=4, metavar=("SIZE", "CONFIG", "REPEATS", "REFERENCE"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        size, config, repeats, reference = args.child
        print(json.dumps(_child(int(size), config, int(repeats), args.sigma, reference == "1")))
        return 0

    import jdr

    print(f"jdr {jdr.__version__}, numba threads {os.environ.get('NUMBA_NUM_THREADS', os.cpu_count())}, "
          f"{os.cpu_count()} CPUs; sigma {args.sigma:g}; each config's own iterations; median of repeats")
    reference_sizes = [int(s) for s in args.reference_sizes.split(",") if s]
    sizes = sorted(set(int(s) for s in args.sizes.split(",") if s) | set(reference_sizes))
    header = (f"{'config':8s} {'size':>5s} {'seconds':>9s} {'us/px':>7s} {'CG its':>7s} {'peak MB':>8s} "
              f"{'base MB':>8s} {'reference s':>12s} {'ratio':>8s} {'mean |diff|':>11s} {'max |diff|':>10s}")
    print(header)
    for config in args.configs.split(","):
        for size in sizes:
            repeats = args.repeats if size <= 1024 else 1
            reference = size in reference_sizes
            proc = subprocess.run([sys.executable, "-m", "benchmark.studies.speed_joint", "--sigma", str(args.sigma),
                                   "--child", str(size), config, str(repeats), "1" if reference else "0"],
                                  capture_output=True, text=True)
            if proc.returncode:
                print(f"{config:8s} {size:5d} failed: {proc.stderr.strip().splitlines()[-1]}")
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            ref = (f"{row['reference_seconds']:12.2f} {row['reference_seconds'] / row['seconds']:8.0f} "
                   f"{row['mean_abs_difference']:11.1e} {row['max_abs_difference']:10.1e}") if reference else ""
            print(f"{config:8s} {size:5d} {row['seconds']:9.3f} {1e6 * row['seconds'] / size**2:7.2f} "
                  f"{row['cg_iterations']:7d} {row['peak_mb']:8.0f} {row['baseline_mb']:8.0f} {ref}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
