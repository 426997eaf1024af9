"""The learned methods' integration checked against their papers on Kodak24.

- FFDNet (colour) on Kodak24 with additive white Gaussian noise (not clipped) at
  sigma 15 / 25 / 50, output rounded to 8 bits, PSNR on the 8-bit RGB images:
  the protocol of the paper's colour table and of KAIR's test script (noise from
  ``numpy.random.seed(0)`` per image), against the published 34.63 / 32.13 / 28.98 dB.
- DemosaicNet (noise-free model) on the RGGB mosaic of each image, beside Malvar 2004
  and Menon 2007 (colour-demosaicing), PSNR on the 8-bit images, whole image and
  without a 10 px border (the demosaicking literature's usual crop).

::

    python -m benchmark.studies.kodak24 --kodak ../shared/kodak24 --out results/kodak24.csv

The images are read where they lie; nothing is copied. One row per image, method and
sigma; the means are printed beside the paper's.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

#: FFDNet's published colour means on Kodak24 (Zhang, Zuo, Zhang 2018).
PUBLISHED_FFDNET = {15: 34.63, 25: 32.13, 35: 30.57, 50: 28.98, 75: 27.27}
BORDER = 10


def read_rgb(path: Path) -> np.ndarray:
    """An 8-bit RGB photo (exits with one line if it cannot be read)."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise SystemExit(f"kodak24: error: {path}: not a readable image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def psnr8(truth: np.ndarray, estimate: np.ndarray, border: int = 0) -> float:
    """PSNR of two 8-bit images (peak 255), without ``border`` px on each side."""
    if border:
        truth, estimate = truth[border:-border, border:-border], estimate[border:-border, border:-border]
    mse = np.mean((truth.astype(np.float64) - estimate.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse))


def to8(image: np.ndarray) -> np.ndarray:
    """A float image in [0, 1] rounded to 8 bits."""
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def ffdnet_kodak(truth8: np.ndarray, sigma: float, *, device: str = "auto", weights: str = "published") -> np.ndarray:
    """KAIR's protocol on one image: seed 0, unclipped AWGN on [0, 1], FFDNet at sigma, 8-bit output.

    ``weights``: the published colour model, or one of jdr's fine-tunes (``jdr``, ``jdr_prior``), told the
    same sigma.
    """
    from jdr.methods.zhang2018 import ffdnet_denoise

    np.random.seed(0)
    clean = truth8.astype(np.float32) / 255.0
    noisy = clean + np.random.normal(0, sigma / 255.0, clean.shape).astype(np.float32)
    return to8(ffdnet_denoise(noisy, sigma / 255.0, device=device, weights=weights))


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kodak", default=os.environ.get("JDR_KODAK", "../shared/kodak24"))
    parser.add_argument("--out", required=True)
    parser.add_argument("--sigmas", default="15,25,50")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--limit", type=int, default=None, help="only the first N images (a quick look)")
    parser.add_argument("--weights", default="published",
                        help="comma-separated FFDNet weights: published, jdr (the separate fine-tune), jdr_prior "
                             "(the joint solver's); rows named ffdnet[weights=...] beside the published ffdnet")
    parser.add_argument("--no-demosaick", action="store_true", help="only FFDNet's rows")
    args = parser.parse_args(argv)
    from benchmark.studies._study import write_rows
    from jdr.cfa import mosaic
    from jdr.methods import _torch
    from jdr.methods.baselines import demosaick
    from jdr.methods.gharbi2016 import demosaicnet_demosaick

    files = sorted(Path(args.kodak).glob("kodim*.png"))[:args.limit]
    if not files:
        print(f"kodak24: error: {args.kodak}: no kodim*.png images", file=sys.stderr)
        return 2
    sigmas = [float(s) for s in args.sigmas.split(",") if s.strip()]
    weight_names = [w.strip() for w in args.weights.split(",") if w.strip()]
    unknown = [w for w in weight_names if w not in ("published", "jdr", "jdr_prior")]
    if unknown:
        print(f"kodak24: error: --weights: no weights {unknown[0]!r} (published, jdr, jdr_prior)", file=sys.stderr)
        return 2
    rows = []
    device = _torch.resolve_device(args.device)
    for path in files:
        truth = read_rgb(path)
        for sigma in sigmas:
            for weights in weight_names:
                start = time.perf_counter()
                estimate = ffdnet_kodak(truth, sigma, device=device, weights=weights)
                method = "ffdnet" if weights == "published" else f"ffdnet[weights={weights}]"
                rows.append(dict(image=path.stem, method=method, sigma=f"{sigma:g}",
                                 psnr=f"{psnr8(truth, estimate):.4f}", psnr_border10="",
                                 seconds=f"{time.perf_counter() - start:.3f}"))
        bayer = mosaic(truth.astype(np.float32) / 255.0, "RGGB")
        for name in () if args.no_demosaick else ("demosaicnet", "malvar2004", "menon2007"):
            start = time.perf_counter()
            rgb = (demosaicnet_demosaick(bayer, "RGGB", device=device) if name == "demosaicnet"
                   else demosaick(bayer, "RGGB", algorithm=name))
            seconds = time.perf_counter() - start
            estimate = to8(rgb)
            rows.append(dict(image=path.stem, method=name, sigma="0", psnr=f"{psnr8(truth, estimate):.4f}",
                             psnr_border10=f"{psnr8(truth, estimate, BORDER):.4f}", seconds=f"{seconds:.3f}"))
        print(f"{path.stem}: " + ", ".join(f"{r['method']}@{r['sigma']} {float(r['psnr']):.2f}"
                                          for r in rows if r["image"] == path.stem), flush=True)
    write_rows(args.out, rows)
    print(f"\nKodak24 ({len(files)} images, {device}, {_torch.torch_threads()} threads): mean PSNR dB")
    for sigma in sigmas:
        for method in dict.fromkeys(r["method"] for r in rows if r["method"].startswith("ffdnet")):
            mean = np.mean([float(r["psnr"]) for r in rows if r["method"] == method and float(r["sigma"]) == sigma])
            paper = PUBLISHED_FFDNET.get(int(sigma))
            print(f"  {method} sigma {sigma:g}: {mean:.2f}"
                  + (f" (paper {paper:.2f}, {mean - paper:+.2f})" if paper else ""))
    for name in () if args.no_demosaick else ("demosaicnet", "malvar2004", "menon2007"):
        part = [r for r in rows if r["method"] == name]
        print(f"  {name:12s} noise-free: {np.mean([float(r['psnr']) for r in part]):.2f} "
              f"(without {BORDER} px border {np.mean([float(r['psnr_border10']) for r in part]):.2f}), "
              f"{np.median([float(r['seconds']) for r in part]):.2f} s median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
