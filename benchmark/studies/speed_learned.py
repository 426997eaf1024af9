"""Speed and memory of the learned methods (DemosaicNet, FFDNet), against ``hql`` and ``joint``.

Each (method, size) runs in a fresh child process, so its peak resident memory
(``ru_maxrss``, which counts PyTorch's own allocations) is its own; beside it the
peak of the same child after one warm-up call at 64 px (PyTorch and the weights
loaded). Prints the median wall time over ``--repeats`` runs of
``jdr.rectify(..., method=M, sigma=15)`` and its ratio to ``hql`` and to the
default ``joint`` run in the same child on the same input, and the runtime,
device and threads. For ``joint[config=pnp, prior=D]`` also the separate pipeline
with the same ``D`` (the method ``D``), timed in the same child on the same input,
and the ratio to it. With ``--out`` the rows go to a CSV as well::

    python -m benchmark.studies.speed_learned --sizes 512,1024 --out results/speed_learned.csv
    python -m benchmark.studies.speed_learned --sizes 512 --repeats 3 --out results/speed_jointness.csv \
        --methods "joint[config=pnp,prior=ffdnet];joint[config=pnp,prior=ffdnet,iterations=1];joint[config=pnp,prior=nlm]"

The input is a textured plane rendered in code (:mod:`jdr.synthetic`), 180 deg
fisheye to 16 mm pinhole, RGGB, sigma = 15.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

METHODS = ("demosaicnet", "ffdnet", "ffdnet_demosaicnet", "ffdnet_demosaicnet[denoise=bayer]", "ffdnet[noise_level=map]")
SIGMA = 15.0


def _child(size: int, spec: str, repeats: int, device: str) -> dict:
    import torch

    import jdr
    from benchmark.bench import parse_method_spec
    from benchmark.jointness import separate_pipeline
    from benchmark.studies._study import median_seconds
    from benchmark.studies.speed_joint import _inputs, _peak_rss_mb
    from jdr.methods import _torch, get_method

    method = parse_method_spec(spec)

    def with_device(name, params):  # the methods that run on a device (not nlm, hql...)
        return dict(params, device=device) if "device" in get_method(name).parameters() else dict(params)

    options = with_device(method.name, method.params)
    jdr.rectify(*_inputs(64, SIGMA), method=method.name, sigma=SIGMA, **options)  # torch and the weights loaded
    baseline = _peak_rss_mb()
    bayer, map_x, map_y = _inputs(size, SIGMA)
    seconds = median_seconds(lambda: jdr.rectify(bayer, map_x, map_y, method=method.name, sigma=SIGMA, **options),
                             repeats)[0]
    peak = _peak_rss_mb()
    separate = None
    matched = separate_pipeline(spec)  # a PnP spec's separate pipeline, its prior with the same weights
    if matched:
        prior = parse_method_spec(matched)
        separate = median_seconds(lambda: jdr.rectify(bayer, map_x, map_y, method=prior.name, sigma=SIGMA,
                                                      **with_device(prior.name, prior.params)), repeats)[0]
    hql = median_seconds(lambda: jdr.rectify(bayer, map_x, map_y, method="hql"), repeats)[0]
    joint = median_seconds(lambda: jdr.rectify(bayer, map_x, map_y, method="joint", sigma=SIGMA), repeats)[0]
    return dict(method=spec, size=size, seconds=round(seconds, 4), us_per_px=round(1e6 * seconds / size ** 2, 3),
                peak_mb=round(peak), baseline_mb=round(baseline), hql_seconds=round(hql, 4),
                joint_seconds=round(joint, 4), ratio_hql=round(seconds / hql, 1), ratio_joint=round(seconds / joint, 2),
                separate_seconds=None if separate is None else round(separate, 4),
                ratio_separate=None if separate is None else round(seconds / separate, 2),
                runtime=f"torch {torch.__version__}", device=_torch.resolve_device(device),
                threads=torch.get_num_threads(), repeats=repeats)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="512,1024")
    parser.add_argument("--methods", default=";".join(METHODS), help="method specs separated by ';'")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--out", default=None, help="also write the rows to this CSV")
    parser.add_argument("--child", nargs=3, metavar=("SIZE", "SPEC", "REPEATS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        size, spec, repeats = args.child
        print(json.dumps(_child(int(size), spec, int(repeats), args.device)))
        return 0
    print(f"{os.cpu_count()} CPUs; sigma {SIGMA:g}; median of {args.repeats} runs; each row a fresh process")
    print(f"{'method':34s} {'size':>5s} {'seconds':>8s} {'us/px':>6s} {'peak MB':>8s} {'base MB':>8s} "
          f"{'x hql':>6s} {'x joint':>7s} {'x sep':>6s}  runtime, device, threads")
    rows = []
    for spec in filter(None, args.methods.split(";")):
        for size in (int(s) for s in args.sizes.split(",") if s):
            proc = subprocess.run([sys.executable, "-m", "benchmark.studies.speed_learned", "--device", args.device,
                                   "--child", str(size), spec, str(args.repeats)], capture_output=True, text=True)
            if proc.returncode:
                print(f"{spec:34s} {size:5d} failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{spec:34s} {size:5d} {row['seconds']:8.3f} {row['us_per_px']:6.2f} {row['peak_mb']:8d} "
                  f"{row['baseline_mb']:8d} {row['ratio_hql']:6.1f} {row['ratio_joint']:7.2f} "
                  f"{row['ratio_separate'] or float('nan'):6.2f}  {row['runtime']}, "
                  f"{row['device']}, {row['threads']}", flush=True)
    if args.out and rows:
        from benchmark.studies._study import write_rows

        write_rows(args.out, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
