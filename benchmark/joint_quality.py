"""Quality of the joint solver against the baselines, per scene and noise level.

Runs ``bilinear``, ``hql``, ``nlm`` (a denoising pipeline) and ``joint``
(``auto`` and ``thesis`` configurations)
on York frames (when ``--york`` is given) and on textured planes rendered in
code, and prints mean PSNR/SSIM per (dataset, sigma, method) plus the gain of
``joint`` over ``bilinear``. PSNR/SSIM follow ``SPEC.md`` section 5 (full image,
valid mask for the synthetic scenes). The noise is seeded per image.

Usage::

    python -m benchmark.joint_quality --york ../shared/york --frames 0001,0002,0003 --sigmas 0,15
"""

from __future__ import annotations

import argparse
import time
import warnings

import pandas as pd

import jdr
from jdr.cfa import mosaic
from jdr.noise import awgn
from jdr.synthetic import synthetic_pair

METHODS = (("bilinear", {}), ("hql", {}), ("nlm", {}), ("joint", {"config": "auto"}),
           ("joint-thesis", {"config": "thesis"}))


def _items(york, frames, synthetic, size):
    if york:
        from jdr.datasets import PairedDataset

        data = PairedDataset(york)
        for scene in data.scenes:
            for frame in frames or data.frames(scene):
                if frame in data.frames(scene):
                    pair = data.load(scene, frame)
                    yield "york", scene, frame, pair.fisheye, pair.pinhole, pair.map, None
    for name in synthetic:
        fisheye, pinhole, rmap = synthetic_pair(size, 180.0, texture_name=name)
        yield "synthetic", name, "0001", fisheye, pinhole, rmap, rmap.mask()


def run(york=None, frames=None, sigmas=(0, 15), synthetic=("astronaut", "coffee", "rocket", "chelsea"), size=256,
        seed=0) -> pd.DataFrame:
    rows = []
    for dataset, scene, frame, fisheye, pinhole, rmap, mask in _items(york, frames, synthetic, size):
        for sigma in sigmas:
            bayer = awgn(mosaic(fisheye), sigma, seed, image_id=f"{dataset}/{scene}/{frame}")
            for label, params in METHODS:
                method = label.split("-")[0]
                start = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method=method, sigma=sigma, **params)
                rows.append(dict(dataset=dataset, scene=scene, frame=frame, sigma=sigma, method=label,
                                 psnr=jdr.metrics.psnr(pinhole, out, mask), ssim=jdr.metrics.ssim(pinhole, out, mask),
                                 seconds=time.perf_counter() - start))
    return pd.DataFrame(rows)


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    mean = table.groupby(["dataset", "sigma", "method"])[["psnr", "ssim", "seconds"]].mean().reset_index()
    base = mean[mean.method == "bilinear"][["dataset", "sigma", "psnr", "ssim"]]
    joined = mean.merge(base, on=["dataset", "sigma"], suffixes=("", "_bilinear"))
    joined["dpsnr"] = joined.psnr - joined.psnr_bilinear
    joined["dssim"] = joined.ssim - joined.ssim_bilinear
    return joined.drop(columns=["psnr_bilinear", "ssim_bilinear"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--york", help="York dataset folder (or any folder in its layout)")
    parser.add_argument("--frames", default="0001,0002,0003", help="frames per scene ('' for all)")
    parser.add_argument("--sigmas", default="0,15")
    parser.add_argument("--size", type=int, default=256, help="size of the synthetic scenes")
    parser.add_argument("--per-scene", action="store_true", help="also print the per-scene table")
    args = parser.parse_args(argv)
    table = run(args.york, [f for f in args.frames.split(",") if f], [float(s) for s in args.sigmas.split(",")],
                size=args.size)
    if args.per_scene:
        per_scene = table.groupby(["dataset", "scene", "sigma", "method"])[["psnr", "ssim"]].mean().unstack("method")
        print(per_scene.to_string(float_format=lambda v: f"{v:.3f}"))
        print()
    print(summarise(table).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
