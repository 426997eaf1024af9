"""Choose a method's parameters on the tuning frames only: York frames 0006 and 0010 of each scene.

``jdr bench`` on the project's tuning images (never the ones reported on) for a
list of method specs, then the mean PSNR / SSIM of each spec per sigma, best
first. The CSV is resumable like any bench CSV. ``benchmark.studies.tune_bm3d`` and
``benchmark.studies.tune_learned`` are this with their grids::

    python -m benchmark.studies.tune --york ../shared/york --out tune.csv --methods "nlm[h_ratio=0.6],nlm" --sigmas 5,15
"""

from __future__ import annotations

import argparse
import sys

from ..bench import BenchConfig, run_bench
from ..cli import _split_methods as split_methods
from ..leaderboard import leaderboard, load_results

TUNING_FRAMES = {6, 10}

__all__ = ["TUNING_FRAMES", "tune", "main"]


def tune(york: str, out: str, methods: tuple[str, ...], sigmas: tuple[float, ...], *, workers: int = 2) -> None:
    """Bench ``methods`` on the tuning frames at ``sigmas`` into ``out``; print each sigma's ranking."""
    run_bench(BenchConfig(root=york, out=out, york=True, methods=methods, sigmas=sigmas, frames=TUNING_FRAMES,
                          workers=workers))
    board = leaderboard(load_results([out]))
    board = board[board["method"].isin(methods)]
    for sigma, part in board.groupby("sigma"):
        print(f"sigma {sigma:g} (York frames {sorted(TUNING_FRAMES)}, n = {int(part['n'].max())} images):")
        for _, row in part.sort_values("psnr", ascending=False).iterrows():
            print(f"  {row['method']:44s} {row['psnr']:.3f} dB  SSIM {row['ssim']:.4f}  {row['seconds']:.2f} s")


def parser_for(description: str, *, methods: str | None = None, sigmas: str = "15") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--york", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--methods", required=methods is None, default=methods)
    parser.add_argument("--sigmas", default=sigmas)
    parser.add_argument("--workers", type=int, default=2)
    return parser


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    args = parser_for(__doc__.splitlines()[0]).parse_args(argv)
    tune(args.york, args.out, tuple(split_methods(args.methods)),
         tuple(float(s) for s in args.sigmas.split(",")), workers=args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
