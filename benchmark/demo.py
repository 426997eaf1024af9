"""``make demo``: the main job on the built-in default.

1. Render the ``default`` dataset preset with Blender into ``out/demo`` (or reuse
   a finished one: re-running skips intact views), and calibrate it
   (``calibration.h5``);
2. mosaic every fisheye render (RGGB, seeded noise at sigma = 0 and 15), rectify
   it with each method using the calibrated map (the thesis's protocol), and
3. print mean PSNR/SSIM against the pinhole renders per sigma and method.

Without bpy it falls back to textured planes rendered in code (:mod:`jdr.synthetic`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

import jdr
from jdr.cfa import mosaic
from jdr.noise import awgn
from jdr.synthetic import synthetic_pair

OUT = Path("out") / "demo"


def _pairs(root: Path | None, size: int, fov_deg: float):
    if root is not None:
        from jdr.datasets import PairedDataset

        data = PairedDataset(root)
        for pair in data:
            yield pair.scene, pair.frame, pair.fisheye, pair.pinhole, pair.map
        return
    for name in ("astronaut", "coffee"):
        fisheye, pinhole, rmap = synthetic_pair(size, fov_deg, texture_name=name)
        yield name, "0001", fisheye, pinhole, rmap


def run(root: Path | None = None, size: int = 256, fov_deg: float = 180.0, sigmas=(0, 15), seed: int = 0):
    rows = []
    for scene, frame, fisheye, pinhole, rmap in _pairs(root, size, fov_deg):
        mask = rmap.mask()
        for sigma in sigmas:
            bayer = awgn(mosaic(fisheye), sigma, seed, image_id=f"{scene}/{frame}")
            for method in jdr.methods():
                start = time.perf_counter()
                out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method=method, sigma=sigma)
                rows.append(dict(scene=scene, frame=frame, sigma=sigma, method=method,
                                 psnr=jdr.metrics.psnr(pinhole, out, mask), ssim=jdr.metrics.ssim(pinhole, out, mask),
                                 seconds=time.perf_counter() - start))
    return pd.DataFrame(rows)


def _prepare_dataset(out: Path) -> Path | None:
    try:
        import bpy  # noqa: F401
    except ImportError:
        print("bpy is not installed: using textured planes rendered in code instead of Blender renders")
        return None
    from datagen.calibrate import calibrate_dataset
    from datagen.dataset import render_dataset

    start = time.perf_counter()
    render_dataset(out, preset="default")
    print(f"dataset: {out} (rendered or verified in {time.perf_counter() - start:.0f} s)")
    result = calibrate_dataset(out)
    print(f"calibration: {out / 'calibration.h5'}: reprojection RMS {result.rms:.3f} px, calibrated vs analytic "
          f"map {result.map_rms_px:.3f} px RMS ({int(result.used.sum())} of {len(result.files)} boards)")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(OUT), help="dataset folder (default: out/demo)")
    parser.add_argument("--synthetic", action="store_true", help="skip Blender; use textured planes")
    args = parser.parse_args(argv)
    root = None if args.synthetic else _prepare_dataset(Path(args.out))
    table = run(root)
    summary = table.groupby(["sigma", "method"])[["psnr", "ssim", "seconds"]].mean().reset_index()
    summary = summary.sort_values(["sigma", "psnr"], ascending=[True, False])
    source = f"{root} ({table.scene.nunique()} scenes, {len(table) // max(1, table.method.nunique() * 2)} pairs)" \
        if root else "synthetic textured planes"
    print(f"jdr {jdr.__version__}: {source}; RGGB mosaic, seeded AWGN; mean over images")
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if root:
        print(f"files: renders and manifest in {root}, calibration in {root / 'calibration.h5'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
