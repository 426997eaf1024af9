"""The README's picture: a fisheye input, its rectified truth and two methods' crops side by side.

Command (the committed ``docs/_static/readme.png``; ``make demo`` renders ``out/demo``)::

    python -m benchmark.figure --data out/demo --scene gallery --frame 0001 --sigma 15 \
        --methods ffdnet,joint --out docs/_static/readme.png

The input is the benchmark's own (the seeded noisy mosaic of ``jdr bench``, shown demosaicked
bilinearly), the crop the window of most detail in the truth (the report's choice), and each
crop's label its PSNR / SSIM over the valid mask of the whole image.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jdr.errors import JdrInputError  # noqa: E402
from jdr.files import check_output_file  # noqa: E402
from jdr.methods.baselines import demosaick  # noqa: E402
from jdr.metrics import psnr, ssim  # noqa: E402

from .bench import _open_dataset, noisy_mosaic, rectify_spec  # noqa: E402
from .report import _crop_box, _save  # noqa: E402

__all__ = ["draw", "main"]


def draw(pair, sigma: float, specs: list[str], out: Path, *, seed: int = 0, pattern: str = "RGGB",
         crop_fraction: float = 0.3) -> dict[str, tuple[float, float]]:
    """Draw the figure into ``out`` (a temporary name, then renamed); return each method's PSNR / SSIM."""
    bayer = noisy_mosaic(pair, sigma, seed, pattern)
    mask = pair.map.mask()
    results = {spec: rectify_spec(spec, bayer, pair.map, pattern=pattern, sigma=sigma) for spec in specs}
    scores = {spec: (psnr(pair.pinhole, image, mask), ssim(pair.pinhole, image, mask)) for spec, image in results.items()}
    side = max(24, int(crop_fraction * min(pair.pinhole.shape[:2])))
    y, x = _crop_box(pair.pinhole, mask, side)
    panels = [("noisy fisheye mosaic (input)", demosaick(bayer, pattern), False),
              ("pinhole render (truth)", pair.pinhole, True), ("truth, crop", pair.pinhole[y:y + side, x:x + side], False)]
    panels += [(f"{spec}: {scores[spec][0]:.2f} dB / {scores[spec][1]:.3f}", results[spec][y:y + side, x:x + side], False)
               for spec in specs]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.0 * len(panels), 3.35))
    for ax, (title, image, boxed) in zip(axes, panels):
        ax.imshow(np.clip(image, 0, 1), interpolation="nearest")
        ax.set_title(title, fontsize=9)
        if boxed:
            ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), side, side, fill=False, edgecolor="yellow", linewidth=1.2))
        ax.set_axis_off()
    fig.suptitle(f"{pair.scene} / {pair.frame}, Gaussian noise sigma {sigma:g} (8-bit units); PSNR / SSIM over the "
                 "rectified image's valid mask", fontsize=9)
    fig.tight_layout()
    _save(fig, out, dpi=100, tight=False)
    return scores


def main(argv: list[str] | None = None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m benchmark.figure", description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="a rendered and calibrated dataset (jdr render + calibrate)")
    parser.add_argument("--scene", required=True)
    parser.add_argument("--frame", required=True)
    parser.add_argument("--sigma", type=float, default=15.0)
    parser.add_argument("--methods", default="ffdnet,joint", help="two or more method specs, comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    from benchmark.cli import _split_methods

    methods = _split_methods(args.methods)
    try:
        if len(methods) < 2:  # one panel beside the truth is not the comparison the picture is for
            raise JdrInputError(f"--methods needs two or more method specs, got {len(methods)} ({args.methods!r})")
        data = _open_dataset(args.data, False, None)
        if args.scene not in data.scenes:
            raise JdrInputError(f"{args.data}: no scene {args.scene} (scenes: {', '.join(data.scenes)})")
        if args.frame not in data.frames(args.scene):
            raise JdrInputError(f"{args.data}: scene {args.scene} has no frame {args.frame}")
        check_output_file(args.out)
        scores = draw(data.load(args.scene, args.frame), args.sigma, list(methods), args.out, seed=args.seed)
    except JdrInputError as error:
        print(f"benchmark.figure: error: {error}", file=sys.stderr)
        return 2
    for spec, (p, s) in scores.items():
        print(f"{spec}: {p:.2f} dB / {s:.3f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
