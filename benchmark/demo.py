"""``make demo``: the baselines on scenes synthesised in code, as a PSNR/SSIM table.

A textured plane is rendered through the equidistant fisheye and the 16 mm
pinhole (:mod:`jdr.synthetic`), the fisheye view is mosaicked (RGGB) with seeded
noise, and every registered method rectifies it with the analytic map. Until the
Blender dataset generator and the benchmark harness land, this is the main job.
"""

from __future__ import annotations

import argparse
import time

import pandas as pd

import jdr
from jdr.cfa import mosaic
from jdr.noise import awgn
from jdr.synthetic import synthetic_pair


def run(size: int = 256, fov_deg: float = 180.0, sigmas=(0, 5, 15), textures=("astronaut", "coffee"),
        seed: int = 0) -> pd.DataFrame:
    rows = []
    for name in textures:
        fisheye, pinhole, rmap = synthetic_pair(size, fov_deg, texture_name=name)
        mask = rmap.mask()
        for sigma in sigmas:
            bayer = awgn(mosaic(fisheye), sigma, seed, image_id=f"synthetic/{name}")
            for method in jdr.methods():
                start = time.perf_counter()
                out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method=method, sigma=sigma)
                seconds = time.perf_counter() - start
                rows.append(dict(scene=name, sigma=sigma, method=method, psnr=jdr.metrics.psnr(pinhole, out, mask),
                                 ssim=jdr.metrics.ssim(pinhole, out, mask), seconds=seconds))
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--fov", type=float, default=180.0)
    args = parser.parse_args(argv)
    table = run(args.size, args.fov)
    summary = table.groupby(["sigma", "method"])[["psnr", "ssim", "seconds"]].mean().reset_index()
    print(f"jdr {jdr.__version__}: synthetic textured planes, {args.size} px, {args.fov:g} deg fisheye -> 16 mm "
          f"pinhole, RGGB, mean over {table.scene.nunique()} scenes")
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
