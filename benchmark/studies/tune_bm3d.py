"""Choose the ``bm3d`` method's noise factor on the tuning frames only.

Runs ``jdr bench`` on York frames 0006 and 0010 of every scene (the project's
tuning images; never the ones reported on) with ``bm3d[noise_factor=F]`` for
each factor, and prints mean PSNR / SSIM per factor and sigma, best first::

    python -m benchmark.studies.tune_bm3d --york ../shared/york --out tune_bm3d.csv [--factors 1.0,1.2,1.4] [--sigmas 15]

The CSV is resumable like any bench CSV. BM3D takes 25-35 s an image here, so
the default grid (3 factors x 8 images x 1 sigma) takes about 7 min with 2 workers.
"""

from __future__ import annotations

import sys

from .tune import TUNING_FRAMES, parser_for, tune

__all__ = ["TUNING_FRAMES", "main"]


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = parser_for(__doc__.splitlines()[0], methods="")
    parser.add_argument("--factors", default="1.0,1.2,1.4")
    args = parser.parse_args(argv)
    methods = tuple(f"bm3d[noise_factor={float(f):g}]" for f in args.factors.split(","))
    tune(args.york, args.out, methods, tuple(float(s) for s in args.sigmas.split(",")), workers=args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
