"""Render noise and render geometry of the dataset generator's settings.

For each preset, renders one view of a scene twice with different Cycles seeds
and prints the PSNR between the two (render noise; goal: far above the sigma = 5
noise floor, i.e. > 45 dB), the render seconds, and the residual shift between
the fisheye render remapped with the analytic map and the pinhole render, by
phase correlation (goal <= 0.05 px).

Usage::

    python -m benchmark.studies.render_noise --presets default,paper --scene teddy
    python -m benchmark.studies.render_noise --presets paper --scene teddy,room --fast
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

import jdr


def measure(preset: str, scene: str, seed: int = 0, *, fast: bool = False) -> dict:
    """Two renders of one view with different seeds: their PSNR and seconds (the render noise)."""
    from blender_scenes import _kit, load
    from datagen.presets import PRESETS
    from datagen.render import Renderer

    settings = replace(PRESETS[preset].render, fast=fast)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        setup = load(scene).build(np.random.default_rng([seed, 5]), 1)
        images, seconds = {}, {}
        for label, s in (("a", settings), ("b", replace(settings, seed=settings.seed + 1000))):
            renderer = Renderer(s)
            if label == "a":
                renderer.configure()
                camera = renderer.camera
            renderer.camera = camera
            _kit.look_at(camera, setup.poses[0])
            for kind in ("fisheye", "perspective"):
                renderer.set_fisheye() if kind == "fisheye" else renderer.set_pinhole()
                path = tmp / f"{label}_{kind}.png"
                seconds[label, kind] = renderer.render(path, seed=s.seed)
                images[label, kind] = jdr.read_image(path)
        size = settings.size
        map_x, map_y = jdr.maps.analytic_map(size, settings.fov_deg)
        remapped = np.clip(jdr.maps.remap(images["a", "fisheye"], map_x, map_y, interpolation="cubic"), 0, 1)

        def grey(a):
            return cv2.cvtColor(a.astype(np.float32), cv2.COLOR_RGB2GRAY).astype(np.float64)

        (dx, dy), _ = cv2.phaseCorrelate(grey(remapped), grey(images["a", "perspective"]),
                                         cv2.createHanningWindow((size, size), cv2.CV_64F))
        out = dict(preset=preset, scene=scene, fast=fast, size=size, samples=settings.samples, denoise=settings.denoise,
                   noise_psnr_fisheye=jdr.metrics.psnr(images["a", "fisheye"], images["b", "fisheye"]),
                   noise_psnr_pinhole=jdr.metrics.psnr(images["a", "perspective"], images["b", "perspective"]),
                   seconds_fisheye=seconds["a", "fisheye"], seconds_pinhole=seconds["a", "perspective"],
                   shift_px=float(np.hypot(dx, dy)),
                   remap_psnr=jdr.metrics.psnr(images["a", "perspective"], remapped))
    return out


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="default,paper")
    parser.add_argument("--scene", default="teddy", help="comma-separated scenes")
    parser.add_argument("--fast", action="store_true", help="with the --fast render settings")
    args = parser.parse_args(argv)
    for preset in args.presets.split(","):
        for scene in args.scene.split(","):
            row = measure(preset, scene, fast=args.fast)
            print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
