"""Choose the learned methods' noise levels and pipeline on the tuning frames only.

The grid (York frames 0006 and 0010 of each scene, 8 images, noise seed 0): FFDNet's
noise factor after Malvar, told as one number (``noise_level=scalar``) or as the
exact per-pixel std of Malvar's output (``noise_level=map``); and the learned
pipeline's two places to denoise (the Bayer sub-images, or Malvar's RGB before
sampling the mosaic again), each over its factor::

    python -m benchmark.studies.tune_learned --york ../shared/york --out tune_learned.csv --sigmas 5,15

About 2-3 s an image at 512 px on 2 cores: the default grid (14 specs x 8 images x 2 sigmas)
takes about 10 min. The choices and their figures are in ``results/README.md``.
"""

from __future__ import annotations

import sys

from .tune import parser_for, tune

GRID = (
    *(f"ffdnet[noise_factor={f}]" for f in (1.5, 1.75, 2.0, 2.25, 2.5)),
    *(f"ffdnet[noise_level=map,noise_factor={f}]" for f in (1.75, 2.0, 2.25)),
    *(f"ffdnet_demosaicnet[noise_factor={f}]" for f in (1.0, 1.25, 1.5)),
    *(f"ffdnet_demosaicnet[denoise=rgb,noise_factor={f}]" for f in (1.75, 2.0, 2.25)),
)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = parser_for(__doc__.splitlines()[0], methods=",".join(GRID), sigmas="5,15")
    args = parser.parse_args(argv)
    from ..cli import _split_methods

    tune(args.york, args.out, _split_methods(args.methods), tuple(float(s) for s in args.sigmas.split(",")),
         workers=args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
