"""Choose the ``bm3d`` method's noise factor on the tuning frames only.

Runs ``jdr bench`` on York frames 0006 and 0010 of every scene (the project's
tuning images; never the ones reported on) with ``bm3d[noise_factor=F]`` for
each factor, and prints mean PSNR / SSIM per factor and sigma, best first::

    python -m benchmark.tune_bm3d --york ../shared/york --out tune_bm3d.csv [--factors 1.0,1.2,1.4] [--sigmas 15]

The CSV is resumable like any bench CSV. BM3D takes 25-35 s an image here, so
the default grid (3 factors x 8 images x 1 sigma) takes about 7 min with 2 workers.
"""

from __future__ import annotations

import argparse
import sys

from .bench import BenchConfig, run_bench
from .leaderboard import leaderboard, load_results

TUNING_FRAMES = {6, 10}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--york", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--factors", default="1.0,1.2,1.4")
    parser.add_argument("--sigmas", default="15")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    factors = [float(f) for f in args.factors.split(",")]
    methods = tuple(f"bm3d[noise_factor={f:g}]" for f in factors)
    run_bench(BenchConfig(root=args.york, out=args.out, york=True, methods=methods,
                          sigmas=tuple(float(s) for s in args.sigmas.split(",")), frames=TUNING_FRAMES,
                          workers=args.workers))
    board = leaderboard(load_results([args.out]))
    for sigma, part in board.groupby("sigma"):
        print(f"sigma {sigma:g} (York frames {sorted(TUNING_FRAMES)}, n = {int(part['n'].max())} images):")
        for _, row in part.sort_values("psnr", ascending=False).iterrows():
            print(f"  {row['method']:28s} {row['psnr']:.3f} dB  SSIM {row['ssim']:.4f}  {row['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
